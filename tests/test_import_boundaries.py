"""The two leaf packages stay leaves: parse every module's imports (ast, nothing is imported).

    planners/  may not import workbench, learners, pybullet or torch
    learners/  may not import workbench, planners, pybullet, ompl or toppra
"""

from __future__ import annotations

import ast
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
