"""Scoop Workbench: the simulated bilateral-teleoperation scooping cell of Ochi et al.

Submodules import PyBullet on use; torch and OMPL are imported only by the commands that need them.
"""

__version__ = "0.1.0"

from workbench.sim.registration import register as _register_env  # noqa: E402 - after the version

_register_env()  # gymnasium.make("scoop_workbench/Scoop-v0") once workbench is imported
