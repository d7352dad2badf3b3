import math

import pytest

from services.local_dwa import DWAParams
from services.local_dwa.recovery import ProgressMonitor, brake_command, rotate_command
from services.local_dwa.window import dynamic_window

P = DWAParams()


def test_progress_monitor_flags_no_progress_and_rearms():
    m = ProgressMonitor(P)
    m.reset(0.0)
    assert not m.update(0.0, 20.0)
    t = 0.0
    while t < P.progress_time - 0.1:  # orbiting: moving, but the remaining path does not shrink
        t += 0.1
        assert not m.update(t, 20.0 - 0.3 * math.sin(t))
    assert m.update(P.progress_time + 0.5, 19.9)
    assert not m.update(P.progress_time + 1.0, 19.9)  # re-armed


def test_progress_resets_the_clock():
    m = ProgressMonitor(P)
    m.reset(0.0, 20.0)
    assert not m.update(P.progress_time - 1.0, 19.4)
    assert not m.update(2 * P.progress_time - 2.0, 19.0)


@pytest.mark.parametrize("v,w", [(0.6, 0.2), (0.0, 0.0), (0.01, -0.3)])
def test_rotate_command_stays_in_the_window_and_turns_toward_the_bearing(v, w):
    win = dynamic_window(v, w, P)
    cv, cw, err = rotate_command(0.0, w, math.pi / 2, win, P)
    assert win.v_lo - 1e-12 <= cv <= win.v_hi + 1e-12
    assert win.w_lo - 1e-12 <= cw <= win.w_hi + 1e-12
    assert abs(cw) <= P.w_max + 1e-12
    assert err == pytest.approx(math.pi / 2)
    assert cw >= w - 1e-12  # accelerating the turn toward +pi/2 (or already at the top)


def test_rotation_lands_on_the_bearing():
    th, w = 0.0, 0.0
    for _ in range(200):
        win = dynamic_window(0.0, w, P)
        _, w, err = rotate_command(th, w, math.pi / 2, win, P)
        th += w * P.dt
    assert th == pytest.approx(math.pi / 2, abs=math.radians(3))
    assert abs(w) < math.radians(6)


def test_brake_keeps_the_curvature():
    win = dynamic_window(0.5, 0.2, P)
    v, w = brake_command(0.5, 0.2, win)
    assert v == pytest.approx(0.48)
    assert w / v == pytest.approx(0.2 / 0.5)


def test_escape_bearing_goes_around_the_corner_toward_the_path():
    import numpy as np

    from services.core.grid import Grid
    from services.local_dwa.critics import Leg
    from services.local_dwa.recovery import escape_bearing
    from services.local_dwa.rollout import ObstacleModel

    b = np.zeros((30, 30), dtype=bool)
    m = ObstacleModel(Grid(b, 1.0))
    # the bottom and right faces of a sensed cell spanning x in [21, 22], y in [18, 19]
    face = np.vstack([np.stack([np.linspace(21, 22, 21), np.full(21, 18.0)], 1),
                      np.stack([np.full(21, 22.0), np.linspace(18, 19, 21)], 1)])
    m.add_points(face)
    # the AGV just right of the cell's lower corner; the path runs west below the cell
    leg = Leg((23.5, 15.5), (21.5, 17.5), (18.5, 17.5), 3.0, 0.0)
    bearing = escape_bearing(m, 22.33, 17.91, 0.35, leg, P)
    assert -math.pi < bearing < -math.pi / 2  # south-west: under the corner, toward the path
    # straight west (along the face) would not keep the clearance
    assert m.clearance(np.array([21.8]), np.array([17.91]))[0] < 0.35


def test_escape_bearing_does_not_lead_into_another_robot_standing_in_front():
    import numpy as np

    from services.core.grid import Grid
    from services.local_dwa.critics import Leg
    from services.local_dwa.recovery import escape_bearing
    from services.local_dwa.rollout import ObstacleModel

    m = ObstacleModel(Grid(np.zeros((30, 30), dtype=bool), 1.0))
    # the path runs east, straight through another robot that touches us from the east
    leg = Leg((10.0, 15.0), (20.0, 15.0), None, 10.0, 0.0)
    free = escape_bearing(m, 10.0, 15.0, 0.35, leg, P)
    assert abs(free) < 0.1  # nothing in the way: east, along the path
    robot = np.array([[10.6, 15.0, 0.0, 0.0, 0.3]])
    bearing = escape_bearing(m, 10.0, 15.0, 0.35, leg, P, movers=robot)
    ex, ey = 10.0 + 0.6 * math.cos(bearing), 15.0 + 0.6 * math.sin(bearing)
    # the escape's end comes no closer to that robot than we are now
    assert math.hypot(ex - 10.6, ey - 15.0) >= 0.6 - 1e-9
    assert abs(bearing) > math.pi / 3
