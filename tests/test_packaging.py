"""The distribution ships every package of the source tree (an explicit list goes stale)."""

from __future__ import annotations

from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

ROOT = Path(__file__).resolve().parents[1]


def test_pyproject_lists_every_package():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for top in ("simgen", "train", "lab") for p in (ROOT / top).rglob("__init__.py")}
    assert found - listed == set(), "add these to [tool.setuptools] packages"
    for package, directory in config.get("package-dir", {}).items():
        assert (ROOT / directory / "__init__.py").is_file() and package in listed


def test_scene_data_ships_with_the_package():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    patterns = config["package-data"]["simgen.scenes"]
    for data in (ROOT / "simgen" / "scenes").iterdir():
        if data.suffix != ".py":
            assert any(data.match(p) for p in patterns), data.name
