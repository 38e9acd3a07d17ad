"""Scoop Workbench: the simulated bilateral-teleoperation scooping cell of Ochi et al.

Submodules import PyBullet on use; torch and OMPL are imported only by the commands that need them.
"""

from learners.version import __version__ as __version__  # the distribution's one version
from workbench.execution.registration import register as _register_env

_register_env()  # gymnasium.make("scoop_workbench/Scoop-v0") once workbench is imported
