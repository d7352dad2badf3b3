import math

import numpy as np

from services.global_planner.maps import load_map
from services.local_dwa import DWAController, DWAParams
from services.local_dwa.baseline import evaluate_loops
from services.local_dwa.evaluate import evaluate
from services.local_dwa.window import dynamic_window

P = DWAParams()


def test_baseline_and_vectorised_choose_the_same_command():
    grid = load_map("paper25")
    c = DWAController(grid, robot_radius=0.3)
    c.set_path(np.array([[1.5, 1.5], [12.5, 2.5], [19.5, 7.5], [23.5, 23.5]]))
    rng = np.random.default_rng(1)
    c.obstacles.add_points(np.vstack([rng.random((40, 2)) * [1.0, 0.2] + [5.0, 2.2], [[3.5, 1.2]]]))
    states = [(1.5, 1.5, 0.1, 0.3, 0.0), (3.0, 1.7, 0.2, 0.8, 0.1), (11.9, 2.4, 0.5, 0.6, 0.3),
              (4.2, 1.9, 0.0, 0.4, -0.1), (15.0, 4.6, 0.6, 1.0, 0.0)]
    chosen = 0
    for x, y, th, v, w in states:
        c.sub.update(x, y)
        win = dynamic_window(v, w, P, c.sub.speed_cap(x, y))
        ev = evaluate(x, y, th, v, w, win, c.sub.leg(), c.obstacles, 0.3, P)
        bv, bw, bt = evaluate_loops(x, y, th, v, w, win, c.sub.leg(), c.obstacles, 0.3, P)
        if ev.best < 0:
            assert bt == -math.inf
            continue
        chosen += 1
        assert abs(ev.v[ev.best] - bv) < 1e-9 and abs(ev.w[ev.best] - bw) < 1e-9
        assert abs(ev.total[ev.best] - bt) < 1e-9
    assert chosen >= 3
