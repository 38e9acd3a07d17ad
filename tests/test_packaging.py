"""The distribution ships every package and the URDF assets (an installed copy must work outside the checkout)."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _config() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_every_package_folder_is_listed_in_pyproject():
    listed = set(_config()["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for top in ("workbench", "planners", "learners")
             for p in (ROOT / top).rglob("__init__.py") if "__pycache__" not in p.parts}
    assert found - listed == set(), f"add these packages to pyproject.toml: {sorted(found - listed)}"


def test_urdf_assets_ship_inside_the_wheel():
    setuptools = _config()["tool"]["setuptools"]
    assert setuptools["package-dir"]["workbench._urdf"] == "urdf"
    patterns = setuptools["package-data"]["workbench._urdf"]
    assets = [p for p in (ROOT / "urdf").rglob("*") if p.is_file() and p.suffix in (".urdf", ".obj")]
    assert assets
    for asset in assets:
        rel = asset.relative_to(ROOT / "urdf").as_posix()
        assert any(Path(rel).match(pattern) for pattern in patterns), f"{rel} is not shipped"


def test_distribution_name_is_its_own_and_torch_range_admits_2_13():
    project = _config()["project"]
    assert project["name"] not in ("workbench", "planners", "learners")
    torch = next(d for d in project["dependencies"] if d.startswith("torch"))
    assert ">=2.1" in torch and "<2.14" in torch
    assert project["scripts"]["workbench"] == "workbench.cli:main"
