"""Where to find the robots of the ``example-robot-data`` package (test extra).

example-robot-data 6 on PyPI ships the robot files without a Python loader; they sit
under ``<site-packages>/cmeel.prefix/share/example-robot-data/robots``. Their meshes use
``package://example-robot-data/robots/...`` paths, resolved against
:func:`example_robot_data_dir`'s grandparent ``share`` folder.
"""

from __future__ import annotations

import sysconfig
from pathlib import Path

from ..exceptions import URDFNotFoundError

#: Short names of a few robots and their URDF inside the ``robots`` folder.
EXAMPLE_ROBOTS = {
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
}


def example_robot_data_dir() -> Path:
    """The ``robots`` folder of an installed example-robot-data.

    Raises:
        URDFNotFoundError: example-robot-data is not installed
            (``pip install nftsmc-pin[test]`` or ``pip install example-robot-data``).
    """
    tails = ("cmeel.prefix", "share", "example-robot-data", "robots")
    for key in ("purelib", "platlib"):
        candidate = Path(sysconfig.get_paths()[key]).joinpath(*tails)
        if candidate.is_dir():
            return candidate
    raise URDFNotFoundError(
        "example-robot-data is not installed: pip install example-robot-data "
        "(or the extra nftsmc-pin[test])"
    )


def example_robot_urdf(name: str) -> Path:
    """Path of the URDF of ``name``: a key of :data:`EXAMPLE_ROBOTS` or a relative path.

    Raises:
        URDFNotFoundError: the package is missing or has no such robot.
    """
    relative = EXAMPLE_ROBOTS.get(name, name)
    path = example_robot_data_dir() / relative
    if not path.is_file():
        known = ", ".join(sorted(EXAMPLE_ROBOTS))
        raise URDFNotFoundError(f"no example robot {name!r} ({path}); known names: {known}")
    return path
