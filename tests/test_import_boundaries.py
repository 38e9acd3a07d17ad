"""The two leaf packages stay leaves: parse every module's imports (ast, nothing is imported).

    planners/           may not import workbench, learners, pybullet or torch
    learners/           may not import workbench, planners, pybullet, ompl or toppra
    learners/episodes/  the episode contract: only the standard library, numpy, h5py and itself (no torch)
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "planners": {"workbench", "learners", "pybullet", "pybullet_data", "pybullet_utils", "torch"},
    "learners": {"workbench", "planners", "pybullet", "pybullet_data", "pybullet_utils", "ompl", "toppra"},
}


def imported_roots(path: Path) -> set[tuple[str, int]]:
    """Top-level names of every absolute import in ``path`` (inside functions too), with line numbers."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {(alias.name.split(".")[0], node.lineno) for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add((node.module.split(".")[0], node.lineno))
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute | ast.Name)
              and getattr(node.func, "attr", getattr(node.func, "id", "")) in ("import_module", "__import__")
              and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            found.add((node.args[0].value.split(".")[0], node.lineno))
    return found


def modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_leaf_packages_do_not_import_what_they_must_not(package):
    files = modules(package)
    if not files:
        pytest.skip(f"{package}/ has no modules yet")
    offences = [f"{path.relative_to(ROOT)}:{line} imports {name}"
                for path in files for name, line in sorted(imported_roots(path)) if name in FORBIDDEN[package]]
    assert not offences, "\n".join(offences)


def test_the_checker_sees_nested_and_dynamic_imports(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text("import os\ndef f():\n    import pybullet as p\n    from workbench.sim.cell import Cell\n"
                      "    import importlib\n    importlib.import_module('torch.nn')\nfrom . import sibling\n")
    names = {name for name, _ in imported_roots(sample)}
    assert {"os", "pybullet", "workbench", "torch"} <= names and "sibling" not in names


def imported_modules(path: Path) -> set[tuple[str, int]]:
    """Full dotted names of every absolute import in ``path`` (``from a.b import c`` gives ``a.b``)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {(alias.name, node.lineno) for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add((node.module, node.lineno))
    return found


def contract_offences(files: list[Path]) -> list[str]:
    allowed = set(sys.stdlib_module_names) | {"numpy", "h5py"}
    return [f"{path.name}:{line} imports {name}" for path in files for name, line in sorted(imported_modules(path))
            if name.split(".")[0] not in allowed and not (name + ".").startswith("learners.episodes.")]


def test_the_episode_contract_imports_only_stdlib_numpy_h5py_and_itself(tmp_path):
    files = modules("learners/episodes")
    assert files, "learners/episodes/ has no modules"
    offences = contract_offences(files)
    assert not offences, "\n".join(offences)
    sample = tmp_path / "sample.py"
    sample.write_text("import json, h5py\nfrom learners.episodes.spec import OBS_SPEC\n"
                      "def f():\n    import torch\n    from learners.data import EpisodeInfo\n")
    assert sorted(contract_offences([sample])) == ["sample.py:4 imports torch", "sample.py:5 imports learners.data"]
