"""Simulator parameters: the AGV of the paper's Table 2, the range sensor, the watchdog.

One frozen Struct per component; every default carries its unit and its source. Decoding
through msgspec (``msgspec.json.decode(data, type=SimParams)``) runs the range checks.
"""

from __future__ import annotations

import math
from typing import Annotated

import msgspec

from services.core.limits import ACC_V, ACC_W, ROBOT_RADIUS, V_MAX, W_MAX

__all__ = ["SensorParams", "SimParams"]


def _check(obj: msgspec.Struct, positive: tuple[str, ...], non_negative: tuple[str, ...]) -> None:
    """The Meta range checks, also on direct construction (msgspec runs them only on decode)."""
    name = type(obj).__name__
    for f in positive + non_negative:
        v = getattr(obj, f)
        if not math.isfinite(v) or v < 0 or (v == 0 and f in positive):
            need = "> 0" if f in positive else ">= 0"
            raise ValueError(f"{name}.{f} must be a finite number {need}, got {v}")


Pos = Annotated[float, msgspec.Meta(gt=0.0)]
NonNeg = Annotated[float, msgspec.Meta(ge=0.0)]


class SensorParams(msgspec.Struct, frozen=True, kw_only=True):
    """A planar range sensor (2D lidar) mounted at the AGV's centre.

    The paper does not describe its sensor; these defaults are a common safety-lidar class:
    a full circle at 2 degree spacing, reaching twice the 2.5 m braking distance of Table 2.
    """

    beams: Annotated[int, msgspec.Meta(ge=1, le=100_000)] = 180  # [-] rays per scan
    fov: Annotated[float, msgspec.Meta(gt=0.0, le=2 * math.pi)] = 2 * math.pi  # [rad] centred ahead
    max_range: Pos = 5.0  # [m] rays that hit nothing report this range
    range_noise: NonNeg = 0.0  # [m] std of Gaussian noise added to each hit range (0 = exact)

    def __post_init__(self) -> None:
        _check(self, ("fov", "max_range"), ("range_noise",))
        if not 1 <= self.beams <= 100_000:
            raise ValueError(f"SensorParams.beams must be in [1, 100000], got {self.beams}")
        if self.fov > 2 * math.pi + 1e-12:
            raise ValueError(f"SensorParams.fov must be <= 2 pi rad, got {self.fov}")


class SimParams(msgspec.Struct, frozen=True, kw_only=True):
    """AGV limits (Table 2), step (Table 3), footprint, watchdog and noise."""

    dt: Pos = 0.1  # [s] simulation step, the paper's sampling time (Table 3)
    v_max: Pos = V_MAX  # [m/s] Table 2 (services.core.limits)
    v_min: float = 0.0  # [m/s] Table 2 lists no reverse speed; set < 0 to allow backing off
    w_max: Pos = W_MAX  # [rad/s] Table 2: 20 deg/s
    a_v: Pos = ACC_V  # [m/s^2] linear acceleration = deceleration, Table 2
    a_w: Pos = ACC_W  # [rad/s^2] angular acceleration = deceleration, Table 2: 50 deg/s^2
    robot_radius: Pos = ROBOT_RADIUS  # [m] disc footprint (services.core.limits says why 0.3 m)
    cmd_timeout: Pos = 0.5  # [s] watchdog (issue 5): no command for longer -> brake to a stop
    collision_step: Pos = 0.02  # [m] longest straight sub-step between two footprint checks
    clearance_cap: Pos = 5.0  # [m] clearances above this are reported as this value
    odom_noise_xy: NonNeg = 0.0  # [m] std of Gaussian noise on reported x and y (0 = true state)
    odom_noise_theta: NonNeg = 0.0  # [rad] std of Gaussian noise on reported heading
    sensor: SensorParams = SensorParams()

    def __post_init__(self) -> None:
        _check(
            self,
            (
                "dt",
                "v_max",
                "w_max",
                "a_v",
                "a_w",
                "robot_radius",
                "cmd_timeout",
                "collision_step",
                "clearance_cap",
            ),
            ("odom_noise_xy", "odom_noise_theta"),
        )
        if not math.isfinite(self.v_min):
            raise ValueError(f"SimParams.v_min must be finite, got {self.v_min}")
        if self.v_min > self.v_max:
            raise ValueError(f"SimParams.v_min ({self.v_min}) must not exceed v_max ({self.v_max})")
        if self.v_min < -self.v_max:
            raise ValueError(f"SimParams.v_min ({self.v_min}) must be >= -v_max ({-self.v_max})")
