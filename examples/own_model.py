"""Use your own robot: load an MJCF file, build a stack, solve one velocity step.

Run ``python examples/own_model.py`` (or pass another MJCF / URDF path). The stack is
the paper's: joint limits on top (eq. (33)), a 3-D position task for a site, and a
posture task at the lowest priority, solved by the continuous inverse.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import contopt
from contopt.robot import FramePosition, JointLimits, Posture, RobotModel


def main(path: Path, frame: str = "tip") -> np.ndarray:
    """Load ``path``, solve one step of [JointLimits, FramePosition, Posture], return dq."""
    robot = (RobotModel.from_urdf if path.suffix == ".urdf" else RobotModel.from_mjcf)(path)
    print(robot)
    print("limits [deg]:", np.rad2deg(robot.q_min).round(1), np.rad2deg(robot.q_max).round(1))

    q = robot.neutral() + 0.3  # current configuration (inside the limits here)
    _, p = robot.frame_placement(q, frame)
    limits = JointLimits(robot, buffer_fraction=0.2, gain=2.0)
    reach = FramePosition(robot, frame, target=p + [0.10, 0.05, -0.10], gain=1.0)
    posture = Posture(robot, q_ref=robot.neutral(), gain=0.1)

    target_velocity = reach.velocity(q)
    stack: list[contopt.Task | contopt.Inequality] = [
        limits.velocity(q),
        target_velocity,
        posture.velocity(q),
    ]
    sol = contopt.solve_velocity(stack, "continuous")
    assert sol.dq is not None
    J = robot.frame_jacobian(q, frame)[:3]
    print("dq [rad/s]:", sol.dq)
    print("achieved tip velocity:", J @ sol.dq, "desired:", target_velocity.ref)
    return sol.dq


if __name__ == "__main__":
    model = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_name("three_link.xml")
    main(model, *sys.argv[2:3])
