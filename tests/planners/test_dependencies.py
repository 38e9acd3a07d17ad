"""planners/ depends on numpy, ompl and toppra only: never on a simulator, torch or the workbench."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ALLOWED = {"numpy", "ompl", "toppra", "planners", "__future__"}
PACKAGE = Path(__file__).resolve().parents[2] / "planners"


def test_planners_imports_only_numpy_ompl_toppra_and_the_standard_library():
    stdlib = set(sys.stdlib_module_names)
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                assert top in ALLOWED or top in stdlib, f"{path.name} imports {name}"


def test_importing_planners_loads_neither_ompl_nor_toppra_nor_pybullet():
    code = ("import sys, planners; heavy = [m for m in ('ompl', 'toppra', 'pybullet', 'torch', 'workbench') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
