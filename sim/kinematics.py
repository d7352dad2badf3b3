"""AGV kinematics: the paper's eq. 4 and the Table 2 limits, enforced on any command.

The simulator advances each robot by one fixed step ``dt`` with constant ``(v, w)`` exactly
as eq. 4 states it (the heading used for the displacement is the one at the start of the
step), through ``services.core.motion.propagate``: the DWA's rollouts use the same
function, so the controller predicts precisely what the simulator then does.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from services.core.motion import propagate
from sim.params import SimParams

__all__ = ["State", "clamp_command", "brake_command", "integrate", "wrap_angle"]


class State(NamedTuple):
    """True kinematic state of one AGV (fields in the order of ``RobotState``)."""

    x: float  # [m]
    y: float  # [m]
    theta: float  # [rad], wrapped to (-pi, pi]
    v: float  # [m/s] forward speed
    w: float  # [rad/s] yaw rate


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def _finite(value: float) -> float:
    """NaN becomes 0 (no motion); infinities survive to be clamped to the limits."""
    return 0.0 if math.isnan(value) else float(value)


def clamp_command(v_cmd: float, w_cmd: float, v: float, w: float, p: SimParams) -> tuple[float, float]:
    """The velocities the AGV actually reaches in one step from ``(v, w)`` towards a command.

    Eq. 5 (hard limits ``[v_min, v_max]``, ``[-w_max, w_max]``) intersected with eq. 6 (the
    dynamic window ``v +- a_v dt``, ``w +- a_w dt``): whatever arrives, absurd or NaN, the
    motors can do no more than this.
    """
    v_cmd = min(max(_finite(v_cmd), p.v_min), p.v_max)
    w_cmd = min(max(_finite(w_cmd), -p.w_max), p.w_max)
    dv, dw = p.a_v * p.dt, p.a_w * p.dt
    v_new = min(max(v_cmd, v - dv), v + dv)
    w_new = min(max(w_cmd, w - dw), w + dw)
    # the window may reach outside eq. 5 only if the current state already was (it never is)
    return min(max(v_new, p.v_min), p.v_max), min(max(w_new, -p.w_max), p.w_max)


def brake_command(v: float, w: float, p: SimParams) -> tuple[float, float]:
    """Velocities after one step of braking at the maximum decelerations towards rest."""
    return clamp_command(0.0, 0.0, v, w, p)


def integrate(x: float, y: float, theta: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """Eq. 4 with ``v_x = v``, ``v_y = 0``: the pose after ``dt`` at constant ``(v, w)``.

    ``x' = x + v dt cos(theta)``, ``y' = y + v dt sin(theta)``, ``theta' = theta + w dt``;
    computed by the DWA's own ``propagate`` so that there is one motion model, heading wrapped.
    """
    x1, y1, th1 = propagate(x, y, theta, v, w, dt)
    return float(x1), float(y1), wrap_angle(float(th1))
