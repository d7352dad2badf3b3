"""Motion messages: odometry (``agv/<robot>/odom``), commands (``cmd_vel``) and range scans (``scan``).

Lockstep: the simulator stamps step ``k`` as ``stamp_ns = k * dt_ns`` and sets ``step = k``;
the DWA echoes that step in its ``Twist`` so the simulator knows which step it answers. Both
carry the ``plan_seq`` of the plan in force, so that every reaction to step ``k`` (a replan
included) is applied before step ``k + 1`` (docs/services.md).
"""

from __future__ import annotations

from typing import Annotated

import msgspec
from msgspec import Meta

from .types import MAX_SCAN_RAYS, Count, Finite, NonNegative, Positive, RobotId, StampNs, Step

__all__ = ["Odometry", "Twist", "Scan"]


class Odometry(msgspec.Struct, frozen=True, kw_only=True):
    """Pose and velocity of one AGV (eq. 4 state of the paper: x, y, theta, v, w)."""

    stamp_ns: StampNs
    robot_id: RobotId
    x: Finite  # [m]
    y: Finite  # [m]
    theta: Finite  # [rad] heading, counter-clockwise from +x
    v: Finite  # [m/s] linear velocity
    w: Finite  # [rad/s] angular velocity
    step: Step = -1  # lockstep step index k (stamp_ns = k * dt_ns), -1 in real-time mode
    collided: bool = False  # the simulator saw the footprint touch an obstacle
    # lockstep: the plan (``Path.seq``) this step runs under, as the simulator knows it; a DWA
    # answers the step only once it holds that plan (docs/services.md, the virtual clock)
    plan_seq: Count = 0
    radius: NonNegative = 0.0  # [m] the robot's disc footprint (0 = not announced)
    # robots the simulator steps (each publishes one odometry per step; 0 = not announced): a
    # fleet-wide consumer (the traffic layer) knows when it has a whole step
    fleet: Count = 0


class Twist(msgspec.Struct, frozen=True, kw_only=True):
    """A velocity command. The simulator clamps it to the AGV's limits (paper Table 2, eqs. 5-6)."""

    stamp_ns: StampNs
    robot_id: RobotId
    v: Finite  # [m/s]
    w: Finite  # [rad/s]
    step: Step = -1  # the odometry step this command answers (lockstep), -1 otherwise
    plan_seq: Count = 0  # the plan (``Path.seq``) the command was computed under (after any replan)


class Scan(msgspec.Struct, frozen=True, kw_only=True):
    """A planar range scan: ray ``k`` points at ``theta + angle_min + k * angle_increment``.

    A range equal to ``range_max`` means nothing was hit. ``x, y, theta`` is the pose the
    scan was taken at, so a consumer can place the hits without matching odometry.
    """

    stamp_ns: StampNs
    robot_id: RobotId
    angle_min: Finite  # [rad] relative to the robot heading
    angle_increment: Finite  # [rad]
    range_max: Positive  # [m]
    ranges: Annotated[list[NonNegative], Meta(max_length=MAX_SCAN_RAYS)]  # [m]
    x: Finite = 0.0  # [m] pose of the sensor when the scan was taken
    y: Finite = 0.0  # [m]
    theta: Finite = 0.0  # [rad]
    step: Step = -1
    range_min: NonNegative = 0.0  # [m]
