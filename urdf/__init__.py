"""The robot description as data: the generated URDF/SRDF files and where to find them.

Paths are resolved from this package, never from the working directory, so the files are found from
an installed wheel, an editable install or a test run alike.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
ROBOT_NAME = "workcell_robot"


def urdf_path() -> Path:
    """The committed URDF of the lift + UR5e-class arm + three-finger hand."""
    return PACKAGE_DIR / f"{ROBOT_NAME}.urdf"


def srdf_path() -> Path:
    """The SRDF beside the URDF: self-collision pairs to ignore."""
    return PACKAGE_DIR / f"{ROBOT_NAME}.srdf"
