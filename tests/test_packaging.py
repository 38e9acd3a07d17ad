"""The distribution ships every package and the URDF assets (an installed copy must work outside the checkout).

The wheel is built once per run from a copy of the tree with the installed setuptools (the PEP 517 call pip makes;
`pip wheel . --no-deps` took 4.4 s on the 2-core machine, the direct call ~1.5 s), unpacked, and imported in a
subprocess run outside the checkout.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DIST = "scoop-workbench"
TOPS = ("learners", "planners", "workbench")
COPY_IGNORE = shutil.ignore_patterns(".git", "runs", "out", "build", "dist", "*.egg-info", "__pycache__", ".venv",
                                     "venv", ".gl", ".pytest_cache", ".ruff_cache", "tests", "docs", "benchmarks")


def _source_packages() -> set[str]:
    return {".".join(p.parent.relative_to(ROOT).parts) for top in TOPS for p in (ROOT / top).rglob("__init__.py")
            if "__pycache__" not in p.parts}


def _source_assets() -> list[str]:
    return sorted(p.relative_to(ROOT / "urdf").as_posix() for p in (ROOT / "urdf").rglob("*")
                  if p.is_file() and p.suffix in (".urdf", ".obj"))


def _missing_meshes(urdf_dir: Path) -> list[str]:
    """Mesh files the URDFs in `urdf_dir` reference but that are not there."""
    return [f"{urdf.name}: {name}" for urdf in sorted(urdf_dir.glob("*.urdf"))
            for name in re.findall(r'<mesh\s+filename="([^"]+)"', urdf.read_text())
            if not (urdf_dir / name).is_file()]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    src, out = tmp_path_factory.mktemp("src") / "tree", tmp_path_factory.mktemp("wheel")
    shutil.copytree(ROOT, src, ignore=COPY_IGNORE)
    build = f"from setuptools import build_meta; build_meta.build_wheel({str(out)!r})"
    done = subprocess.run([sys.executable, "-c", build], cwd=src, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    (path,) = out.glob("*.whl")
    return path


def test_the_wheel_holds_every_package_module_and_asset(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    modules = {p.relative_to(ROOT).as_posix() for pkg in _source_packages()
               for p in (ROOT / pkg.replace(".", "/")).glob("*.py")}
    assert modules - names == set(), "packages missing from pyproject.toml [tool.setuptools] packages"
    assets = {f"workbench/_urdf/{a}" for a in _source_assets()}
    assert assets and assets - names == set(), "assets missing from [tool.setuptools.package-data]"
    info = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    entry_points = zipfile.ZipFile(wheel).read(info).decode()
    assert re.search(r"^workbench = workbench\.cli:main$", entry_points, re.M)


def test_the_version_has_one_home_that_the_wheel_and_the_installed_copy_carry(wheel):
    import learners
    import workbench
    from learners.version import __version__

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "learners.version.__version__"}
    assert workbench.__version__ is learners.__version__ is __version__
    info = next(n for n in zipfile.ZipFile(wheel).namelist() if n.endswith(".dist-info/METADATA"))
    assert re.search(r"^Version: (.+)$", zipfile.ZipFile(wheel).read(info).decode(), re.M)[1] == __version__
    # `workbench --version` prints the installed metadata's (README's line: tests/test_readme_commands.py)
    assert metadata.version(DIST) == __version__, "the installed metadata is stale: pip install -e . again"


def test_the_unpacked_wheel_imports_and_loads_its_urdfs_outside_the_checkout(wheel, tmp_path):
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    report = tmp_path / "report.json"
    script = f"""
import importlib, json, pkgutil
import pybullet
tops = [importlib.import_module(t) for t in {TOPS!r}]
packages = sorted(m.name for top in tops for m in pkgutil.walk_packages(top.__path__, top.__name__ + ".") if m.ispkg)
files = [importlib.import_module(p).__file__ for p in packages] + [t.__file__ for t in tops]
from workbench.sim.assets import URDF_DIR
client = pybullet.connect(pybullet.DIRECT)
loaded = {{u.name: pybullet.loadURDF(str(u), physicsClientId=client) for u in sorted(URDF_DIR.glob("*.urdf"))}}
result = {{"packages": packages, "files": files, "urdf_dir": str(URDF_DIR), "loaded": loaded}}
json.dump(result, open({str(report)!r}, "w"))
"""
    env = {**os.environ, "PYTHONPATH": str(site)}  # ahead of the editable install's finder
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(report.read_text())
    assert set(result["packages"]) | set(TOPS) == _source_packages() | {"workbench._urdf"}
    assert all(Path(f).is_relative_to(site) for f in result["files"]), "imported from the checkout, not the wheel"
    urdf_dir = Path(result["urdf_dir"])
    assert urdf_dir == site / "workbench" / "_urdf"
    assert sorted(result["loaded"]) == [a for a in _source_assets() if a.endswith(".urdf")]
    assert all(body >= 0 for body in result["loaded"].values()) and _missing_meshes(urdf_dir) == []


def test_the_installed_distribution_is_this_checkout_with_its_console_script():
    from packaging.requirements import Requirement

    import workbench.cli
    from workbench.sim.assets import URDF_DIR

    dist = metadata.distribution(DIST)
    assert dist.metadata["Name"] not in TOPS  # those names are taken on PyPI by unrelated projects
    assert sorted(dist.read_text("top_level.txt").split()) == sorted(TOPS)
    for top in TOPS:  # the tests run against this tree, not a stale copy in site-packages
        assert Path(__import__(top).__file__).resolve().is_relative_to(ROOT)
    (script,) = [ep for ep in dist.entry_points if ep.group == "console_scripts" and ep.name == "workbench"]
    assert script.value == "workbench.cli:main" and script.load() is workbench.cli.main
    assert (Path(sysconfig.get_path("scripts")) / "workbench").is_file()
    assert {p.name for p in URDF_DIR.iterdir()} >= {Path(a).parts[0] for a in _source_assets()}
    assert _missing_meshes(URDF_DIR) == []
    torch_req = next(Requirement(r) for r in dist.requires if Requirement(r).name == "torch")
    installed = metadata.version("torch").split("+")[0]
    assert torch_req.specifier.contains(installed), f"the installed torch {installed} is outside {torch_req}"
