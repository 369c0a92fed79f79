"""Reading a user's input file within bounds: a regular file of at most a size limit, and the TOML or CSV text in
it, every failure one line naming the file.

A FIFO would block the read and a device such as ``/dev/zero`` never ends, so the file's kind and size are
checked (on the file a link points to) before it is opened. Each reader passes its own error class (``SetupError``,
``TelemetryError``, ...), so that its command reports these as it reports the reader's other errors.
"""

from __future__ import annotations

import csv
import json
import stat
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path

MAX_SHEET_BYTES = 16 * 2**20
"""The largest TOML file read (a setup or vehicle sheet, a channel map, a search space): a sheet holds a few
kilobytes, and the TOML parser reads this much in seconds."""
MAX_DATA_BYTES = 2 * 2**30
"""The largest log, road-profile CSV or OpenCRG road surface read: hours of a car's logging at 1 kHz."""
MAX_TOML_DEPTH = 32
"""The deepest nesting of tables and arrays a TOML file may have (a sheet's deepest, an aero map's grid, is 4):
the parser, and every reader that walks the tables, recurses once per level."""
MAX_HEADER_LINE = 1000
"""The line by which a CSV's header row must have come (after blank lines, or a MoTeC export's metadata): a file
without one is refused there rather than read to its end."""

_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def check_regular_file(path: Path, what: str, error: type[Exception], max_bytes: int) -> None:
    """Refuse ``path`` with ``error`` unless it is a regular file (links followed) of at most ``max_bytes``."""
    try:
        info = Path(path).stat()
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except OSError as err:
        raise error(f"{path}: cannot read the {what} ({err.strerror})") from None
    if not stat.S_ISREG(info.st_mode):
        kind = next((name for test, name in _KINDS if test(info.st_mode)), "not a regular file")
        raise error(f"{path}: expected the {what} to be a regular file, got {kind}")
    if info.st_size > max_bytes:
        raise error(f"{path}: expected a {what} of at most {max_bytes:,} bytes, got {info.st_size:,} bytes")


def read_bytes(path: Path, what: str, error: type[Exception], max_bytes: int = MAX_DATA_BYTES) -> bytes:
    """The bytes of ``path``, once :func:`check_regular_file` has passed it."""
    check_regular_file(path, what, error, max_bytes)
    try:
        return Path(path).read_bytes()
    except OSError as err:
        raise error(f"{path}: cannot read the {what} ({err.strerror})") from None


def read_json(path: Path, what: str, error: type[Exception]):
    """The JSON value in ``path``, a regular file of at most :data:`MAX_SHEET_BYTES`; whatever the parser raises
    (bad syntax, a number of more digits than Python converts, nesting beyond the recursion limit) is one ``error``
    line naming the file."""
    data = read_bytes(path, what, error, MAX_SHEET_BYTES)
    try:
        return json.loads(data.decode("utf-8-sig"))
    except (UnicodeDecodeError, ValueError, RecursionError) as err:  # ValueError: JSONDecodeError, int digits
        raise error(f"{path}: not valid JSON ({type(err).__name__}: {' '.join(str(err).split())[:80]})") from None


def read_toml(path: Path, what: str, error: type[Exception]) -> dict:
    """The TOML table in ``path`` (UTF-8, a byte-order mark allowed), at most :data:`MAX_SHEET_BYTES` and nested
    at most :data:`MAX_TOML_DEPTH` deep; whatever the parser raises is one ``error`` line naming the file."""
    data = read_bytes(path, what, error, MAX_SHEET_BYTES)
    too_deep = f"{path}: not valid TOML: expected tables and arrays nested at most {MAX_TOML_DEPTH} deep, got deeper"
    try:
        table = tomllib.loads(data.decode("utf-8-sig"))  # a byte-order mark is an editor's, not TOML
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise error(f"{path}: not valid TOML ({err})") from None
    except ValueError:  # the parser's int() of more digits than Python converts
        digits = sys.get_int_max_str_digits()
        raise error(f"{path}: not valid TOML: expected numbers of at most {digits} digits, got a longer one") from None
    except RecursionError:
        raise error(too_deep) from None
    if _depth(table) > MAX_TOML_DEPTH:  # dotted keys (a.a.a = 1) nest without recursing in the parser
        raise error(too_deep)
    return table


def _depth(value) -> int:
    """How deep tables and arrays nest in ``value``, counted without recursion (up to one past the limit)."""
    deepest, stack = 0, [(value, 1)]
    while stack and deepest <= MAX_TOML_DEPTH:
        item, depth = stack.pop()
        if isinstance(item, dict | list):
            deepest = max(deepest, depth)
            stack += [(child, depth + 1) for child in (item.values() if isinstance(item, dict) else item)]
    return deepest


def has_a_cell(row: list[str]) -> bool:
    """Whether a CSV row holds anything but blanks."""
    return any(cell.strip() for cell in row)


def read_csv(
    path: Path,
    what: str,
    error: type[Exception],
    is_header: Callable[[list[str]], bool] = has_a_cell,
    *,
    errors: str = "strict",
) -> tuple[list[list[str]], list[tuple[int, list[str]]]]:
    """The CSV text in ``path`` (UTF-8, a byte-order mark allowed; ``errors`` as :func:`open` takes it): the
    non-blank rows before the header, and (line number, row) of the header, the first row ``is_header`` takes,
    and of every non-blank row after it (none where the file has no header). Blank rows are dropped as read, and
    a header not found by :data:`MAX_HEADER_LINE` is refused."""
    check_regular_file(path, what, error, MAX_DATA_BYTES)
    preamble: list[list[str]] = []
    try:
        with Path(path).open(newline="", encoding="utf-8-sig", errors=errors) as f:
            reader = csv.reader(f, strict=True)
            for row in reader:
                if reader.line_num > MAX_HEADER_LINE:
                    raise error(f"{path}: expected a header row within the first {MAX_HEADER_LINE:,} lines, got none")
                if is_header(row):
                    return preamble, [(reader.line_num, row)] + [(reader.line_num, r) for r in reader if has_a_cell(r)]
                if has_a_cell(row):
                    preamble.append(row)
    except (OSError, UnicodeDecodeError, csv.Error) as err:  # an unterminated quote, a cell beyond csv's limit
        raise error(f"{path}: cannot read as CSV text ({err})") from None
    return preamble, []
