"""Registers `ScoopEnv` with Gymnasium as `scoop_workbench/Scoop-v0`, without importing the simulator.

`import workbench` calls `register()`: Gymnasium 1.x loads no plugins from the `gymnasium.envs` entry
point group (pyproject.toml still names this function there, for tools that do), so the id exists once
`workbench` is imported, or through `gymnasium.make("workbench:scoop_workbench/Scoop-v0")`.
"""

from __future__ import annotations

ENV_ID = "scoop_workbench/Scoop-v0"


def register() -> None:
    """Register `ENV_ID` (idempotent: a second call changes nothing)."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="workbench.execution.env:ScoopEnv")
