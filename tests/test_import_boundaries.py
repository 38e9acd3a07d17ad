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


# --- workbench's layers: every sub-package imports only those below it (and the top-level helpers) --------
# The order, lowest first (README "Layout"). "base" is workbench's top-level modules (errors, text, progress,
# cores, provenance, resume, workerpool, raypool): every layer may use them, they use no layer.
# viz sits just above sim: pictures of a cell or an episode, which every layer above may draw.
LAYERS = ("base", "sim", "viz", "planning", "teleop", "data", "perception", "execution", "eval", "interop", "cli")
WORKBENCH = ROOT / "workbench"


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def workbench_imports(path: Path) -> list[tuple[str, int]]:
    """The workbench modules `path` imports (inside functions too, relative imports resolved), with lines;
    `from workbench.sim import cell` names workbench.sim.cell where that is a module."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module_name(path).split(".") if path.name == "__init__.py" else module_name(path).split(".")[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = ".".join(package[:len(package) - node.level + 1] + ([node.module] if node.module else [])) \
                if node.level else node.module
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                is_module = (ROOT / Path(*sub.split("."))).with_suffix(".py").exists() or \
                    (ROOT / Path(*sub.split(".")) / "__init__.py").exists()
                found.append((sub if is_module else base, node.lineno))
    return [(name, line) for name, line in found if name == "workbench" or name.startswith("workbench.")]


def layer_of(module: str) -> str | None:
    """The layer of a workbench module; None for the package root (`workbench/__init__.py`, which only
    registers the env and names the version)."""
    parts = module.split(".")
    if len(parts) == 1:
        return None
    return parts[1] if (WORKBENCH / parts[1]).is_dir() else "base"


def layer_offences(files: list[Path]) -> list[str]:
    offences = []
    for path in files:
        own = layer_of(module_name(path))
        if own is None:
            continue
        for name, line in workbench_imports(path):
            target = layer_of(name) or "base"  # `import workbench` (its version) is the root's, allowed to all
            if target not in LAYERS or own not in LAYERS:
                offences.append(f"{path.relative_to(ROOT)}:{line} imports {name}: "
                                f"{target if target not in LAYERS else own} is in no layer (add it to LAYERS)")
            elif LAYERS.index(target) > LAYERS.index(own):
                offences.append(f"{path.relative_to(ROOT)}:{line} ({own}) imports {name} ({target}), a layer above")
    return offences


def import_cycles(files: list[Path]) -> list[list[str]]:
    """The cycles of the module graph (Tarjan's strongly connected components of more than one module)."""
    graph = {module_name(p): {name for name, _ in workbench_imports(p)} for p in files}
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def test_workbench_sub_packages_import_only_the_layers_below_them():
    offences = layer_offences(modules("workbench"))
    assert not offences, "\n".join(offences) + f"\n(the layers, lowest first: {', '.join(LAYERS)})"


def test_no_two_workbench_modules_import_each_other():
    cycles = import_cycles(modules("workbench"))
    assert not cycles, "import cycles (function-level imports count):\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_the_layer_checker_sees_function_level_and_relative_imports(tmp_path, monkeypatch):
    package = tmp_path / "workbench"
    for sub in ("sim", "eval"):
        (package / sub).mkdir(parents=True)
        (package / sub / "__init__.py").write_text("")
    (package / "errors.py").write_text("")
    (package / "sim" / "env.py").write_text("from workbench.errors import UserError\n"
                                            "def f():\n    from workbench.eval import report\n")
    (package / "eval" / "report.py").write_text("from ..sim import env\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    monkeypatch.setattr(sys.modules[__name__], "WORKBENCH", package)
    files = sorted(package.rglob("*.py"))
    assert layer_offences(files) == ["workbench/sim/env.py:3 (sim) imports workbench.eval.report (eval), a layer above"]
    assert import_cycles(files) == [["workbench.eval.report", "workbench.sim.env"]]
