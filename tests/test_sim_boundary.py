"""Only the simulation package touches a PyBullet client: no `.client` outside workbench/sim/ (ast, nothing imported).

Orchestrators (the execution loop, plan-dataset, collection, teleop, videos, the CLI) go through
`ScoopEnv` or the cell's own methods (`ScoopCell.sense`, `overview_image`, `UR5Arm.tool_aabb`, ...).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "workbench" / "sim"
ALLOWED = {
    # The planner's own collision world: CollisionWorld creates a DIRECT client of its own (never the
    # simulation's), loads arms, table and bowl into it, and answers is_valid(q) ~11,000 times a second.
    "workbench/planning/collision.py",
    # SpoonIK runs PyBullet's IK in that same planning world, with the client's functions bound once for
    # speed (~0.3 ms a solve); it never sees a ScoopCell.
    "workbench/planning/ik.py",
}


def client_accesses(path: Path) -> list[int]:
    """Line numbers of `x.client` (and `getattr(x, "client")`) in `path`."""
    tree = ast.parse(path.read_text(), filename=str(path))

    def named(node: ast.AST) -> bool:
        return (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id in ("getattr", "setattr") and len(node.args) >= 2
                and isinstance(node.args[1], ast.Constant) and node.args[1].value == "client")

    return sorted(node.lineno for node in ast.walk(tree)
                  if (isinstance(node, ast.Attribute) and node.attr == "client") or named(node))


def test_no_client_access_outside_the_simulation_package():
    offences = []
    for path in sorted((ROOT / "workbench").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if SIM in path.parents or rel in ALLOWED:
            continue
        offences += [f"{rel}:{line} reaches into a PyBullet client" for line in client_accesses(path)]
    assert not offences, "\n".join(offences) + "\n(give the cell or the arm a method for it in workbench/sim/)"


def test_the_allowlist_is_still_needed():
    for rel in ALLOWED:
        assert client_accesses(ROOT / rel), f"{rel} no longer touches a client: drop it from ALLOWED"


def test_the_checker_catches_reaching_into_the_cell(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text("def f(cell, arm):\n    lo, hi = cell.client.getAABB(arm.body, arm.tool_link)\n"
                      "    c = getattr(cell, 'client')\n    client = 3\n    return client + arm.clients\n")
    assert client_accesses(sample) == [2, 3]  # not the local name `client`, not `.clients`
