"""A non-editable install works: the wheel carries the MJCF templates and the sheets, and the installed package
replays a lap from another folder, writing into that folder's ``logs/``.

The wheel is built from a copy of the packaged sources (the top folders ``pyproject.toml`` finds its packages in),
so that no ``build/`` folder is left in, or reused from, the working tree. ``PYTHONPATH`` puts the installed copy
ahead of an editable install (whose finder comes after the path's). ``-m "not install"`` leaves this test out.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())
TOP_PACKAGES = [pattern.rstrip("*") for pattern in PROJECT["tool"]["setuptools"]["packages"]["find"]["include"]]
"""The top folders whose packages the wheel carries: ``pyproject.toml``'s ``packages.find`` patterns."""


def run(command: list[str], *, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"{' '.join(command)}: exit {result.returncode}\n{result.stdout}\n{result.stderr}"
    return result


@pytest.mark.install
def test_wheel_installs_and_replays_a_lap_from_another_folder(tmp_path):
    source = tmp_path / "source"
    for package in TOP_PACKAGES:  # a top folder holds its subpackages
        shutil.copytree(REPO / package, source / package, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", PROJECT["project"]["readme"]):
        shutil.copy2(REPO / name, source / name)
    wheels, site = tmp_path / "wheels", tmp_path / "site"
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", str(source), "-w", str(wheels)], cwd=tmp_path)
    [wheel] = wheels.glob("sevenpost-*.whl")
    run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "--target", str(site), str(wheel)],
        cwd=tmp_path,
    )

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    where = run(
        [
            sys.executable,
            "-c",
            "import replay.engine.templates as c; print(c.__file__); print(c.mjcf_path('full_car/scene.xml'))",
        ],
        cwd=elsewhere,
        env=env,
    ).stdout.split()
    assert all(Path(p).is_relative_to(site) for p in where), where  # the installed copy, not the source tree
    run([sys.executable, "-m", "replay.lap", "--duration", "0.5", "--headless"], cwd=elsewhere, env=env)
    written = [p.name for p in (elsewhere / "logs").iterdir()]
    assert any(n.endswith(".summary.json") for n in written) and any(n.endswith(".rrd") for n in written), written
