"""Data folders are found in a checkout, under SIMVO_HOME, or where a wheel installs them."""

from __future__ import annotations

import glob
import sys
import tomllib
from pathlib import Path

from simvo import resources

ROOT = Path(__file__).resolve().parents[1]


def test_source_tree_then_home_then_prefix(tmp_path, monkeypatch):
    assert resources.data_dir("scenes") == ROOT / "scenes"
    (tmp_path / "home" / "scenes").mkdir(parents=True)
    monkeypatch.setenv("SIMVO_HOME", str(tmp_path / "home"))
    assert resources.data_dir("scenes") == tmp_path / "home" / "scenes"
    monkeypatch.delenv("SIMVO_HOME")
    # an installed wheel: no source tree beside the package, the files under <prefix>/share/simvo
    monkeypatch.setattr(resources, "_SOURCE_ROOT", tmp_path / "site-packages")
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "venv"))
    (tmp_path / "venv" / "share" / "simvo" / "flights").mkdir(parents=True)
    assert resources.data_dir("flights") == tmp_path / "venv" / "share" / "simvo" / "flights"
    assert resources.data_dir("model") == tmp_path / "site-packages" / "model"  # missing: named where a checkout has it


def test_the_wheel_ships_every_scene_flight_and_model_file():
    """pyproject's data-files globs cover every file of scenes/, flights/ and model/ (a new subfolder needs a line)."""
    files = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["data-files"]
    shipped = {Path(p).resolve() for patterns in files.values() for pattern in patterns
               for p in glob.glob(str(ROOT / pattern))}
    for dest, patterns in files.items():
        assert all(dest == "share/simvo/" + str(Path(p).parent) for p in patterns), dest
    wanted = {p.resolve() for d in ("scenes", "flights", "model") for p in (ROOT / d).rglob("*") if p.is_file()}
    assert wanted - shipped == set()
