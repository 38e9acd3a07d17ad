"""Scoop Workbench: the simulated bilateral-teleoperation scooping cell of Ochi et al.

Submodules import PyBullet on use; torch and OMPL are imported only by the commands that need them.
"""

__version__ = "0.1.0"
