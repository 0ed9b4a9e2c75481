"""A wheel (``pip install .``, not editable) ships the built-in maps and scenarios, and the package
finds them there; pyproject's package list matches the source tree."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

from setuptools import find_packages

ROOT = Path(__file__).resolve().parents[2]


def test_pyproject_lists_every_package():
    listed = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    found = find_packages(str(ROOT), include=["pe_game*", "learners*"])
    assert sorted(listed) == sorted(found + ["pe_game._data"])


def test_wheel_ships_the_maps_and_the_package_finds_them(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
    for name in ("pe_game", "learners", "scenarios"):
        shutil.copytree(ROOT / name, src / name, ignore=ignore)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", str(src),
                    "-w", str(tmp_path / "dist")], check=True, cwd=tmp_path, capture_output=True)
    wheel, = (tmp_path / "dist").glob("pe_game-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {f"pe_game/_data/maps/env{i}.toml" for i in range(1, 5)} | {
        "pe_game/_data/thesis.toml", "pe_game/_data/env1/res1/generalization.toml", "learners/presets/rl.toml"}
    assert expected <= names
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)  # the files an install of the wheel puts in site-packages
    code = ("import pe_game.resources as r, pe_game.maps as m, pe_game.thesis as t; "
            "print(r.scenarios_dir()); print(','.join(m.builtin_map_names())); print(len(t.dataset_sizes()))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True,
                         cwd=tmp_path, env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"}).stdout.split()
    assert out == [str(site / "pe_game" / "_data"), "env1,env2,env3,env4", "10"]
