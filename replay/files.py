"""Writing files so that nobody ever sees half of one (a temporary name beside the target, then a rename), naming
them (a suffix appended to a stem whose name may hold dots), and the output folders they go into: checked before a
run, and replaced only where this project made them (:func:`output_folder`, :func:`replaced_folder`)."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` on success, remove it on failure."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        tmp.chmod(0o666 & ~umask)  # mkstemp makes 0600; give the file the mode a plain open() would
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_atomically(path: Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def append_suffix(stem: Path, suffix: str) -> Path:
    """``stem`` with ``suffix`` added to its whole name: ``sine_1.5hz`` + ``.summary.json`` ->
    ``sine_1.5hz.summary.json``, where :meth:`pathlib.Path.with_suffix` would replace ``.5hz``."""
    stem = Path(stem)
    return stem.with_name(stem.name + suffix)


def write_png(path: Path, figure, dpi: int = 110) -> None:
    """Save a matplotlib ``figure`` as a PNG at ``path``, atomically (:func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format="png", dpi=dpi)


OUTPUT_MARKER = ".sevenpost-output"
"""The file a command writes into each output folder it makes whole: which command made it and the files it wrote
there. Only such a folder, holding nothing else, is ever replaced (:func:`output_folder`)."""


class OutputFolderError(ValueError):
    """An ``--out`` that cannot or must not be the command's output folder: the message names the option and why."""


def output_folder(
    path: Path, *, option: str = "--out", replaced_by: str | None = None, inputs: dict | None = None
) -> Path:
    """``path``, checked before anything is computed or written as a folder a command can write its outputs into:
    a folder, or a path where one can be made (not a file, not under a file, no dangling symbolic link) where this
    user may write. Else an :class:`OutputFolderError`.

    A command that writes its own named files into the folder (``replaced_by`` None) leaves whatever else is there.
    A command that replaces the whole folder (``replaced_by``: the command, as its :data:`OUTPUT_MARKER` names it)
    may replace an empty folder, or one it made itself holding only the files it wrote; never a symbolic link, the
    current folder or a folder holding it, nor one of ``inputs`` (option -> path or None) or a folder holding one.
    """
    path = Path(path)
    where = f"{option} {path}"
    try:
        if path.is_symlink() and (replaced_by or not path.is_dir()):
            target = "a folder" if path.is_dir() else "a file" if path.exists() else "nothing"
            raise OutputFolderError(f"{where}: is a symbolic link to {target}; give a folder's own path")
        if path.exists() and not path.is_dir():
            raise OutputFolderError(f"{where}: is a file, not a folder")
        existing = next(p for p in (path, *path.parents) if os.path.lexists(p))
        if not existing.is_dir():
            raise OutputFolderError(f"{where}: {existing} is a file (or a link to nothing), not a folder")
        if not os.access(existing, os.W_OK | os.X_OK):
            raise OutputFolderError(f"{where}: cannot write in {existing}")
        if replaced_by and path.is_dir():
            _check_replaceable(path, where, replaced_by, inputs or {})
    except OSError as err:  # a name too long for the file system, a loop of links
        raise OutputFolderError(f"{where}: {err.strerror}") from None
    return path


def _check_replaceable(path: Path, where: str, made_by: str, inputs: dict) -> None:
    folder = path.resolve()
    here = Path.cwd().resolve()
    if folder == here or folder in here.parents:
        relation = "is" if folder == here else "holds"
        raise OutputFolderError(f"{where}: {relation} the current folder; give another folder")
    for option, given in inputs.items():
        source = given and Path(given).resolve()
        if source and (folder == source or folder in source.parents):
            relation = "is" if folder == source else "holds"
            raise OutputFolderError(f"{where}: {relation} {option} {given}; give another folder")
    record = _marker(path)
    if record is None:
        held = min(os.listdir(path), default=None)
        if held is not None:
            raise OutputFolderError(
                f"{where}: holds {held!r:.80}, and no {OUTPUT_MARKER} in it says {made_by} made it: replacing it could "
                "delete files of yours; give a new or empty folder"
            )
        return
    if record["made_by"] != made_by:
        raise OutputFolderError(
            f"{where}: is an output folder of {record['made_by']!r:.80}, which {made_by} does not replace; give "
            "another folder"
        )
    written = {OUTPUT_MARKER, *record["files"]}
    foreign = next((entry for entry in _entries(path) if entry not in written), None)
    if foreign:
        raise OutputFolderError(
            f"{where}: holds {foreign!r:.80}, which {made_by} did not write and replacing the folder would delete; "
            "move it, or give another folder"
        )


def _marker(folder: Path) -> dict | None:
    """The :data:`OUTPUT_MARKER` record in ``folder`` (``made_by``, ``files``), or None where there is none."""
    marker = folder / OUTPUT_MARKER
    if marker.is_symlink() or not marker.is_file():  # never open a FIFO or a device in its place
        return None
    try:
        record = json.loads(marker.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None
    if not isinstance(record, dict) or not isinstance(record.get("made_by"), str):
        return None
    files = record.get("files")
    return record if isinstance(files, list) and all(isinstance(f, str) for f in files) else None


def _entries(folder: Path) -> Iterator[str]:
    """Every file (and link, never followed) under ``folder``, as a path relative to it; folders are opened."""
    for root, folders, files in os.walk(folder):
        base = Path(root).relative_to(folder)
        links = [name for name in folders if os.path.islink(os.path.join(root, name))]
        yield from ((base / name).as_posix() for name in (*files, *links))


@contextlib.contextmanager
def replaced_folder(path: Path, made_by: str, *, option: str = "--out") -> Iterator[Path]:
    """Yield an empty folder beside ``path`` to write a command's outputs into. When the block ends, mark it as
    ``made_by``'s (:data:`OUTPUT_MARKER`, listing its files) and put it in the place of ``path``, which
    :func:`output_folder` checked before the run and checks again now (what it holds may have changed since). On an
    error nothing is left, and ``path`` is as it was."""
    given, path = path, Path(os.path.abspath(path))  # "a/.." named, so that the rename has a name to take
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.name[:40]}.", suffix=".tmp") as tmp:
        staging = Path(tmp) / "new"
        staging.mkdir()
        yield staging
        record = {"made_by": made_by, "files": sorted(_entries(staging))}
        (staging / OUTPUT_MARKER).write_text(json.dumps(record, indent=1) + "\n")
        output_folder(given, option=option, replaced_by=made_by)
        if path.exists():
            path.rename(Path(tmp) / "old")  # removed with the temporary folder
        staging.rename(path)
