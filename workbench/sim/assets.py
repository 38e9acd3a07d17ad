"""The one place that knows where the URDF assets live.

In a checkout (or an editable install) they are the repository's top-level `urdf/`; in an installed
wheel they ship inside the package as `workbench/_urdf` (see pyproject.toml).
"""

from __future__ import annotations

from pathlib import Path

from workbench.errors import MissingFileError

_HERE = Path(__file__).resolve().parent


def _find_urdf_dir() -> Path:
    for candidate in (_HERE.parents[1] / "urdf", _HERE.parent / "_urdf"):
        if (candidate / "ur5_slave.urdf").is_file():
            return candidate
    # Before the first `python -m workbench.sim.asset_builder` only the checkout's folder exists.
    return _HERE.parents[1] / "urdf"


URDF_DIR = _find_urdf_dir()


def asset_path(name: str) -> str:
    """Absolute path of an asset file, e.g. `asset_path("ur5_slave.urdf")`."""
    path = URDF_DIR / name
    if not path.is_file():
        raise MissingFileError(
            f"asset {name!r} not found in {URDF_DIR}; regenerate the assets with "
            "`python -m workbench.sim.asset_builder` or reinstall the package"
        )
    return str(path)
