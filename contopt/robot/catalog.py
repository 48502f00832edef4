"""The robots contopt can load by name, and :func:`load_robot` for a name or a file.

Built-in names (:func:`robot_names`):

* ``"pa10"``: the 7-joint Mitsubishi PA-10 of the paper's simulations
  (``contopt/robot/models/pa10.xml``, sources in the file's header);
* ``"puma560"``: the 6-joint PUMA 560 of the paper's real-robot experiment (Section VI-B,
  Fig. 8; ``contopt/robot/models/puma560.xml``, Corke & Armstrong-Helouvry's data);
* ``"ur5"``: Universal Robots' UR5 from the ``example-robot-data`` wheel
  (``ur_description/urdf/ur5_joint_limited_robot.urdf``, joints limited to +/- pi), read
  from the installed package, never downloaded (``pip install contopt[robots]``).

Anything else is a path to an MJCF (``.xml``) or URDF (``.urdf``) file.
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Callable
from pathlib import Path

from contopt.exceptions import InputError, MissingDependency
from contopt.robot.model import RobotModel

_UR5_FILE = "ur_description/urdf/ur5_joint_limited_robot.urdf"


def _example_robot_data(relative: str) -> Path:
    """A file of the installed ``example-robot-data`` distribution (its cmeel prefix)."""
    try:
        files = importlib.metadata.files("example-robot-data") or []
    except importlib.metadata.PackageNotFoundError:
        what = f"robot file {relative!r}"
        raise MissingDependency(what, "example-robot-data", "robots") from None
    for f in files:
        if str(f).endswith("robots/" + relative):
            return Path(str(f.locate()))
    raise InputError("robot", f"a file of the installed example-robot-data, {relative!r}", "none")


_BUILTIN: dict[str, Callable[[], RobotModel]] = {
    "pa10": RobotModel.pa10,
    "puma560": RobotModel.puma560,
    "ur5": lambda: RobotModel.from_urdf(_example_robot_data(_UR5_FILE)),
}


def robot_names() -> list[str]:
    """Names :func:`load_robot` accepts besides file paths."""
    return sorted(_BUILTIN)


def load_robot(robot: str | Path) -> RobotModel:
    """A built-in robot by name, or an MJCF / URDF file by path.

    Parameters
    ----------
    robot : str or Path
        One of :func:`robot_names`, or a path ending in ``.xml`` (MJCF) or ``.urdf``.

    Raises
    ------
    InputError
        Neither a known name nor an existing model file, or a model file that the
        engines cannot read or on which they disagree (the message names the file).
    MissingDependency
        A built-in robot whose package is not installed.
    """
    if isinstance(robot, str) and robot in _BUILTIN:
        return _BUILTIN[robot]()
    p = Path(robot)
    if p.suffix.lower() == ".urdf":
        return RobotModel.from_urdf(p)
    if p.suffix.lower() == ".xml":
        return RobotModel.from_mjcf(p)
    raise InputError(
        "robot",
        f"one of {robot_names()} or a path to an .xml (MJCF) or .urdf file",
        repr(str(robot)),
    )


def is_builtin(robot: str) -> bool:
    """Whether ``robot`` is a built-in name (not a path)."""
    return robot in _BUILTIN
