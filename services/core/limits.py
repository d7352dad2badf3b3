"""The AGV's limits (paper Table 2) and footprint: one default for every component that needs them.

The simulator enforces these limits, the DWA plans within them and the planner inflates the
map by the footprint radius; each reads its default from here, so that they cannot disagree.
"""

from __future__ import annotations

import math

__all__ = ["ACC_V", "ACC_W", "ROBOT_RADIUS", "V_MAX", "W_MAX"]

# [m] disc footprint: the inflation radius of the planner (paper 1.1), the DWA's collision disc
# and the simulator's body. The paper inflates by the circumscribed radius but gives none;
# 0.3 m (a 0.6 m wide AGV) keeps paper25's one-cell (1 m) passages open with 0.2 m each side.
ROBOT_RADIUS = 0.3
V_MAX = 1.0  # [m/s] Table 2, max linear velocity
W_MAX = math.radians(20.0)  # [rad/s] Table 2: 20 deg/s
ACC_V = 0.2  # [m/s^2] Table 2 linear acceleration (= deceleration: Table 2 gives one value)
ACC_W = math.radians(50.0)  # [rad/s^2] Table 2: 50 deg/s^2 (= deceleration)
