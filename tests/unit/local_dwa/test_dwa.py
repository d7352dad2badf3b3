"""The controller: states, safety, sensing, recovery, and a tiny closed loop on paper25."""

import math

import numpy as np
import pytest

from services.bench.dwa import sampled_scan
from services.core.grid import Grid
from services.core.motion import propagate
from services.global_planner.maps import load_map
from services.local_dwa import DWAController, DWAParams, RobotState
from services.local_dwa.rollout import StaticField
from services.local_dwa.window import dynamic_window

P = DWAParams()
R = 0.3
# a key-point path on paper25 (start, turning points, goal) keeping clear of its obstacles
PAPER25_PATH = np.array([[1.5, 1.5], [12.5, 2.5], [19.5, 7.5], [19.5, 15.5], [23.5, 19.5], [23.5, 23.5]])


def _room(res=0.1, size=10.0):
    n = int(round(size / res))
    return Grid(np.zeros((n, n), dtype=bool), res)


def _in_window(out, s):
    win = dynamic_window(s.v, s.w, P)
    return win.v_lo - 1e-9 <= out.v <= win.v_hi + 1e-9 and win.w_lo - 1e-9 <= out.w <= win.w_hi + 1e-9


def test_idle_without_a_path_brakes():
    c = DWAController(_room())
    s = RobotState(5.0, 5.0, 0.0, 0.5, 0.1)
    out = c.step(s)
    assert out.state == "idle" and out.v == pytest.approx(0.48) and _in_window(out, s)


def test_bad_radius():
    with pytest.raises(ValueError, match="robot_radius"):
        DWAController(_room(), robot_radius=0.0)


def test_follows_toward_the_sub_target_with_scores():
    c = DWAController(_room(), debug=True)
    c.set_path(np.array([[2.0, 5.0], [8.0, 5.0]]))
    s = RobotState(2.0, 5.0, 0.0, 0.5, 0.0)
    out = c.step(s)
    assert out.state == "following" and _in_window(out, s)
    assert out.v == pytest.approx(0.52)  # open room, straight at the target: accelerate
    assert set(out.scores) >= {"heading", "clearance", "velocity", "total"}
    assert out.scores["total"] == pytest.approx(sum(v for k, v in out.scores.items() if k != "total"))
    assert out.candidates.shape == (55, P.steps, 2) and out.chosen.shape == (P.steps, 2)
    assert out.candidate_scores.max() == pytest.approx(out.scores["total"])


def test_never_chooses_a_colliding_command_and_brakes_when_all_collide():
    grid = _room()
    c = DWAController(grid, robot_radius=R, debug=True)
    c.set_path(np.array([[1.0, 5.0], [9.0, 5.0]]))
    wall = np.stack([np.full(41, 3.0), np.linspace(3.0, 7.0, 41)], axis=1)  # a sensed wall across the path
    # at 1 m/s, 1.6 m before the wall: it needs 2.5 m to stop, so nothing is admissible
    s = RobotState(3.0 - 1.6, 5.0, 0.0, 1.0, 0.0)
    out = c.step(s, wall)
    assert out.state == "recovering" and out.replan  # braking, and asking for a way around
    assert out.v == pytest.approx(0.98) and _in_window(out, s)
    assert np.all(out.candidate_scores == -np.inf)
    # a sensed post 0.6 m ahead, 0.34 m to the left of the centre line: going straight or left
    # it cannot stop in time; turning right it passes. The chosen command is an admissible one.
    c2 = DWAController(grid, robot_radius=R)
    c2.set_path(np.array([[1.0, 5.0], [9.0, 5.0]]))
    s = RobotState(2.0, 5.0, 0.0, 0.5, 0.0)
    out = c2.step(s, np.array([[2.6, 5.34]]))
    ev = c2.last_eval
    assert ev.admissible.any() and not ev.admissible.all()
    assert ev.best >= 0 and ev.admissible[ev.best] and _in_window(out, s)
    assert out.w < 0  # the right turn
    assert not ev.admissible[(np.abs(ev.w) < 1e-9)].any()


def test_braking_to_a_stop_in_front_of_a_wall_never_touches_it():
    grid = _room()
    c = DWAController(grid, robot_radius=R)
    c.set_path(np.array([[1.0, 5.0], [9.0, 5.0]]))
    wall = np.stack([np.full(81, 6.0), np.linspace(1.0, 9.0, 81)], axis=1)
    x, y, th, v, w = 1.0, 5.0, 0.0, 0.0, 0.0
    for _ in range(400):
        s = RobotState(x, y, th, v, w)
        out = c.step(s, wall)
        assert _in_window(out, s)
        x, y, th = propagate(x, y, th, out.v, out.w, P.dt)
        v, w = out.v, out.w
        assert np.min(np.hypot(wall[:, 0] - x, wall[:, 1] - y)) > R
    assert x < 6.0 - R


def test_sensed_points_become_cells_and_ask_for_a_replan():
    grid = load_map("paper25")
    c = DWAController(grid, robot_radius=R)
    c.set_path(PAPER25_PATH)
    # hits on the left face of cell (5, 1) (x = 5), seen from the start; and hits on the static map
    hits = np.array([[5.0, 1.2], [5.0, 1.5], [5.0, 1.8], [3.0, 3.5]])
    out = c.step(RobotState(1.5, 1.5, 0.0), hits)
    assert sorted(map(tuple, out.obstacle_cells.tolist())) == [(5, 1)]
    assert out.replan and out.reason == "sensed obstacle on the path"
    again = c.step(RobotState(1.5, 1.5, 0.0), hits)
    assert len(again.obstacle_cells) == 0 and not again.replan  # reported once


def test_fail_and_reached_states():
    c = DWAController(_room())
    c.set_path(np.array([[2.0, 5.0], [5.0, 5.0]]))
    c.fail("no_path")
    out = c.step(RobotState(2.0, 5.0, 0.0, 0.3, 0.0))
    assert out.state == "failed" and out.reason == "no_path" and out.v == pytest.approx(0.28)
    c.set_path(np.array([[2.0, 5.0], [5.0, 5.0]]))
    out = c.step(RobotState(4.8, 5.0, 0.0, 0.01, 0.0))
    assert out.state == "reached" and out.v == 0.0
    assert c.step(RobotState(4.8, 5.0, 0.0)).state == "reached"


def test_stuck_in_a_pocket_asks_for_a_replan_and_recovers_within_limits():
    c = DWAController(_room(), robot_radius=R)
    c.set_path(np.array([[2.0, 5.0], [8.0, 5.0]]))
    # a U-shaped pocket of sensed points opening backwards, around the robot
    t = np.linspace(-math.pi / 2, math.pi / 2, 60)
    pocket = np.stack([3.0 + 0.8 * np.cos(t), 5.0 + 0.8 * np.sin(t)], axis=1)
    x, y, th, v, w = 2.8, 5.0, 0.0, 0.0, 0.0
    reasons = []
    for _ in range(300):
        s = RobotState(x, y, th, v, w)
        out = c.step(s, pocket)
        assert _in_window(out, s) and abs(out.w) <= P.w_max + 1e-12
        if out.replan:
            reasons.append(out.reason)
        x, y, th = propagate(x, y, th, out.v, out.w, P.dt)
        v, w = out.v, out.w
        assert np.min(np.hypot(pocket[:, 0] - x, pocket[:, 1] - y)) > R
    assert any(r.startswith("blocked") or r == "no progress" for r in reasons)
    assert c.state in ("recovering", "following")


def _replan(known: np.ndarray, x: float, y: float) -> np.ndarray:
    """Key points of an 8-connected A* path on the known cells, from the robot's cell to the goal."""
    from services.global_planner.astar import astar, compress_path

    cells, _ = astar(known, (int(x), int(y)), (23, 23), "octile")
    pts = compress_path(cells + 0.5)
    return np.vstack([[x, y], pts[1:-1], [23.5, 23.5]])


def _drive(grid: Grid, world: np.ndarray, path: np.ndarray, t_max: float = 120.0):
    c = DWAController(grid, robot_radius=R)
    c.set_path(path)
    known = grid.blocked.copy()
    field = StaticField(grid.with_blocked(world))
    x, y, th, v, w = 1.5, 1.5, math.pi / 4, 0.0, 0.0
    t, min_clear, out = 0.0, np.inf, None
    while t < t_max:
        s = RobotState(x, y, th, v, w)
        out = c.step(s, sampled_scan(world, x, y))
        assert _in_window(out, s)
        if out.state == "reached":
            break
        if len(out.obstacle_cells):
            known[out.obstacle_cells[:, 1], out.obstacle_cells[:, 0]] = True
        if out.replan:  # what the runner does: feed the cells to the planner and replan
            c.set_path(_replan(known, x, y))
        x, y, th = propagate(x, y, th, out.v, out.w, P.dt)
        v, w = out.v, out.w
        min_clear = min(min_clear, float(field.distance(np.array([x]), np.array([y]))[0]) - R)
        t += P.dt
    return out, t, min_clear, (x, y)


def test_tiny_loop_reaches_the_goal_on_paper25():
    grid = load_map("paper25")
    out, t, min_clear, (x, y) = _drive(grid, grid.blocked, PAPER25_PATH)
    assert out.state == "reached"
    assert math.hypot(x - 23.5, y - 23.5) <= P.goal_tolerance
    assert min_clear > 0.0
    assert t < 60.0  # simulated seconds (a behaviour, not a speed measurement)


def test_tiny_loop_goes_around_an_unknown_obstacle_on_paper25():
    grid = load_map("paper25")
    world = grid.blocked.copy()
    world[1:3, 8] = True  # two cells across the first segment, unknown to the controller
    out, t, min_clear, _ = _drive(grid, world, PAPER25_PATH)
    assert out.state == "reached" and min_clear > 0.0


def test_holonomic_option_commands_a_lateral_velocity_within_its_window():
    p = DWAParams(vy_max=0.3)
    c = DWAController(_room(), p, robot_radius=R)
    c.set_path(np.array([[5.0, 5.0], [5.0, 8.0]]))  # the target is to the robot's left
    out = c.step(RobotState(5.0, 5.0, 0.0, 0.0, 0.0, vy=0.0))
    assert out.state == "following"
    assert 0.0 < out.vy <= p.acc_v * p.dt + 1e-12  # strafing toward it is part of the choice


@pytest.mark.parametrize("res", [0.1, 0.25])
def test_clearance_term_in_metres_on_a_fine_handmade_world(res):
    n = int(round(10 / res))
    b = np.zeros((n, n), dtype=bool)
    b[:, int(round(7.0 / res)):] = True  # a wall filling x >= 7 m
    c = DWAController(Grid(b, res), robot_radius=R, debug=True)
    c.set_path(np.array([[6.6, 2.0], [6.6, 8.0]]))  # along the wall, 0.4 m from it
    out = c.step(RobotState(6.6, 2.0, math.pi / 2, 0.0, 0.0))
    ev = c.last_eval
    still = np.flatnonzero((ev.v == 0.0) & (ev.w == 0.0))[0]
    assert ev.min_clear[still] == pytest.approx(0.4 - R, abs=1e-6)  # 0.1 m, not 1 m or 0.01 m
    assert out.state == "following"
    c2 = DWAController(Grid(b, res), robot_radius=R)
    c2.set_path(np.array([[5.0, 2.0], [5.0, 8.0]]))
    c2.step(RobotState(5.0, 2.0, math.pi / 2, 0.0, 0.0))
    ev2 = c2.last_eval
    still = np.flatnonzero((ev2.v == 0.0) & (ev2.w == 0.0))[0]
    assert ev2.min_clear[still] == pytest.approx(2.0 - R, abs=1e-6)


def test_recovery_started_while_rolling_stops_on_the_checked_arc_first():
    c = DWAController(_room(), robot_radius=R)
    c.set_path(np.array([[2.0, 5.0], [8.0, 5.0]]))
    c._start_recovery()  # as after "no progress" at speed
    s = RobotState(3.0, 5.0, 0.0, 0.4, -0.2)
    out = c.step(s)
    assert out.state == "recovering" and _in_window(out, s)
    assert out.v == pytest.approx(0.38) and out.w / out.v == pytest.approx(-0.2 / 0.4)
