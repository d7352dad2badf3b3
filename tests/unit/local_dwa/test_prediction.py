"""Moving discs in the rollouts: checked where they will be, not where they were seen."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.core.grid import Grid
from services.local_dwa import DWAController, DWAParams, RobotState
from services.local_dwa.prediction import as_movers, moving_clearance, moving_clearance_numpy
from sim import SimParams, Simulator, Walker, World


def test_kernel_matches_the_numpy_reading() -> None:
    rng = np.random.default_rng(0)
    xs, ys = rng.uniform(0, 10, (40, 30)), rng.uniform(0, 10, (40, 30))
    mv = np.column_stack([rng.uniform(0, 10, (7, 2)), rng.uniform(-1, 1, (7, 2)), rng.uniform(0.2, 0.5, 7)])
    a = moving_clearance(xs, ys, 0.1, mv, 3.0)
    assert a == pytest.approx(moving_clearance_numpy(xs, ys, 0.1, mv, 3.0), abs=1e-12)
    assert (a <= 3.0).all() and moving_clearance(xs, ys, 0.1, None, 3.0).min() == 3.0


def test_a_mover_is_anywhere_between_here_and_where_its_velocity_takes_it() -> None:
    # one rollout standing still at (5, 5) for 20 steps; a disc passing through it at t = 1.0 s
    xs, ys = np.full((1, 20), 5.0), np.full((1, 20), 5.0)
    mv = [[5.0, 4.0, 0.0, 1.0, 0.3]]  # from (5, 4) at 1 m/s toward +y
    c = moving_clearance(xs, ys, 0.1, mv, 5.0)[0]
    k = int(np.argmin(c))
    assert k == 9 and c[k] == pytest.approx(-0.3)  # column 9 = after 10 steps = 1.0 s
    assert c[0] == pytest.approx(0.9 - 0.3)  # after 0.1 s it can be 0.9 m away at the closest
    # and from then on it may be standing right here (it may have stopped): never clear again
    assert c[9:] == pytest.approx(-0.3)


def test_bad_movers_are_refused() -> None:
    with pytest.raises(ValueError, match="x, y, vx, vy, r"):
        as_movers(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="finite"):
        as_movers([[0.0, 0.0, math.nan, 0.0, 0.3]])


def _open(n: int = 30, res: float = 0.5) -> Grid:
    b = np.zeros((n, n), dtype=bool)
    b[0, :] = b[-1, :] = b[:, 0] = b[:, -1] = True
    return Grid(b, res)


def test_a_walker_crossing_ahead_makes_the_fast_candidates_inadmissible() -> None:
    p = DWAParams()
    ctrl = DWAController(_open(), p, robot_radius=0.3)
    ctrl.set_path(np.array([[2.0, 7.5], [13.0, 7.5]]))
    s = RobotState(3.0, 7.5, 0.0, 0.8, 0.0)
    free = ctrl.step(s, None)
    # a walker that reaches the AGV's line 1.6 m ahead in 2 s, when the AGV at 0.8 m/s would be there
    crossing = np.array([[4.6, 5.5, 0.0, 1.0, 0.3]])
    ctrl2 = DWAController(_open(), p, robot_radius=0.3)
    ctrl2.set_path(np.array([[2.0, 7.5], [13.0, 7.5]]))
    ev_free = ctrl.last_eval
    out = ctrl2.step(s, None, crossing)
    ev = ctrl2.last_eval
    assert ev is not None and ev_free is not None
    assert ev.admissible.sum() < ev_free.admissible.sum()  # the walker's predicted path rules some out
    assert out.v < free.v or out.w != free.w  # and the AGV does something else than in free space
    # the walker seen where it is now, frozen there, would not be in the way at all
    frozen = crossing.copy()
    frozen[:, 2:4] = 0.0
    ctrl3 = DWAController(_open(), p, robot_radius=0.3)
    ctrl3.set_path(np.array([[2.0, 7.5], [13.0, 7.5]]))
    ctrl3.step(s, None, frozen)
    assert ctrl3.last_eval.admissible.sum() == ev_free.admissible.sum()


def _drive(predict: bool) -> tuple[str, float, int]:
    """Closed loop with the simulator: the AGV from rest along y = 10 to x = 16 on an open map, a
    walker from (9, 4.5) walking north at 0.8 m/s across that line just when the AGV gets there
    (it waits rather than walk into the AGV, as the simulator's walkers do). ``predict``: the
    DWA is given the walker's state (x, y, v, r). Returns the final state, the time [s] and the
    collisions counted by the simulator."""
    walker = Walker(x=9.0, y=4.5, r=0.3, speed=0.8, waypoints=[(9.0, 18.0)], patience=100.0)
    sim = Simulator(World(_open(40), [walker]), SimParams(), robots={"agv": (2.0, 10.0, 0.0)})
    ctrl = DWAController(_open(40), DWAParams(), robot_radius=0.3)
    ctrl.set_path(np.array([[2.0, 10.0], [16.0, 10.0]]))
    out, k = None, 0
    for k in range(900):  # noqa: B007 - k is the step count after the loop
        s = sim.state("agv")
        mv = sim.world.movers_state()  # x, y, r, vx, vy
        movers = mv[:, [0, 1, 3, 4, 2]] if predict else None
        out = ctrl.step(RobotState(s.x, s.y, s.theta, s.v, s.w), None, movers)
        if out.state == "reached":
            break
        sim.step({"agv": (out.v, out.w)})
    return out.state, k * 0.1, len(sim.collisions)


def test_the_agv_yields_to_a_walker_crossing_in_front_and_reaches() -> None:
    _, _, blind_collisions = _drive(predict=False)
    assert blind_collisions > 0  # not knowing the walker, the AGV drives into it
    state, t, collisions = _drive(predict=True)
    assert state == "reached" and collisions == 0  # predicting it, the AGV yields and arrives


def test_a_walker_right_behind_does_not_relax_the_margin_to_one_ahead() -> None:
    # the AGV stands 1 cm from a walker behind it (inside its margin) and drives at 0.3 m/s toward
    # one standing 0.3 m ahead; every admissible command must still stop the margin short of that one
    from services.local_dwa.evaluate import evaluate
    from services.local_dwa.prediction import braking_rollout
    from services.local_dwa.rollout import ObstacleModel
    from services.local_dwa.subtargets import SubTargets
    from services.local_dwa.window import dynamic_window

    p, r = DWAParams(), 0.3
    x0 = 5.0
    behind = [x0 - (r + 0.3 + 0.01), 7.5, 0.0, 0.0, 0.3]
    ahead = [x0 + r + 0.3 + 0.3, 7.5, 0.0, 0.0, 0.3]
    grid = _open()
    movers = np.array([behind, ahead])
    leg = SubTargets(np.array([[x0, 7.5], [13.0, 7.5]]), p).leg()
    win = dynamic_window(0.3, 0.0, p)
    ev = evaluate(x0, 7.5, 0.0, 0.3, 0.0, win, leg, ObstacleModel(grid), r, p, 0.0, movers)
    adm = np.flatnonzero(ev.admissible)
    xs, ys, moving = braking_rollout(x0, 7.5, 0.0, ev.v[adm], ev.w[adm], p.dt, p.dec_v, p.dec_w)
    gap = moving_clearance(xs, ys, p.dt, movers[1:], 5.0) - r  # to the walker ahead only
    assert (np.where(moving, gap, np.inf) >= p.safety_margin - 1e-9).all()
    assert (ev.v[adm] < 0.3).any()  # braking is admissible: the AGV is not stuck between them


def test_a_movers_disc_covers_what_was_seen_of_it_but_not_its_neighbours() -> None:
    from services.local_dwa.dwa import cover_hits

    sensor = (0.0, 0.0)
    fitted = np.array([[2.2, 0.0, 0.0, 0.0, 0.3]])  # fitted 0.2 m too far: the walker is at (2.0, 0)
    arc = np.array([[2.0 - 0.3 * math.cos(a), 0.3 * math.sin(a)] for a in np.linspace(-1.0, 1.0, 9)])
    out = cover_hits(fitted, arc, sensor)
    d = np.hypot(arc[:, 0] - out[0, 0], arc[:, 1] - out[0, 1])
    assert (d < out[0, 4]).all() and out[0, 4] <= 0.3 + 0.3  # every hit inside, growth bounded
    # a neighbour beside and behind it (farther from the sensor than the centre) is not its own
    neighbour = np.array([[2.55, 0.3], [2.6, 0.25]])  # within reach of its surface
    assert cover_hits(fitted, neighbour, sensor)[0, 4] == 0.3


@pytest.mark.parametrize("seed", range(6))
def test_compiled_braking_rollout_equals_the_numpy_reading(seed):
    from services.local_dwa.prediction import braking_rollout, braking_rollout_numpy

    rng = np.random.default_rng(seed)
    v, w = rng.uniform(-0.5, 1.5, 33), rng.uniform(-1.2, 1.2, 33)
    v[:3] = 0.0, 1.0, -0.2  # standing, and speeds that stop on a step boundary
    vy = rng.uniform(-0.3, 0.3, 33) if seed % 2 else 0.0
    args = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-4, 4), v, w, 0.1, 2.0, 3.0, vy)
    a, b = braking_rollout(*args), braking_rollout_numpy(*args)
    assert a[0].shape == b[0].shape and np.array_equal(a[2], b[2])
    for x, y in zip(a[:2], b[:2], strict=True):
        # the same operations in the same order; only cos/sin may differ in the last bit
        # where numpy uses its own SIMD versions
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)


def test_a_walker_that_stood_still_for_a_while_becomes_an_obstacle_for_the_planner() -> None:
    # a walker crosses in view of a standing AGV and then stands at its waypoint: while it walks
    # and just after, none of its cells goes to the planner; once it stood still for a few
    # seconds it blocks the way as a box would, and its cells are reported
    from services.local_dwa.clearing import Beams
    from sim.params import SensorParams
    from sim.sensors import RangeSensor

    walker = Walker(x=8.0, y=4.0, r=0.3, speed=1.0, waypoints=[(8.0, 7.0)], patience=1000.0)
    world = World(_open(40), [walker])
    sensor = RangeSensor(SensorParams(max_range=8.0))
    ctrl = DWAController(_open(40), DWAParams(moving_world=True), robot_radius=0.3)
    ctrl.set_path(np.array([[5.0, 5.5], [5.5, 5.5]]))
    s = RobotState(5.0, 5.5, 0.0, 0.0, 0.0)
    reported_at = []
    for k in range(100):
        scan = sensor.scan(world, s.x, s.y, s.theta)
        out = ctrl.step(s, scan.points_xy, None, Beams.from_scan(scan, s.x, s.y, 8.0))
        if len(out.obstacle_cells):
            reported_at.append(round(0.1 * k, 1))
        world.move_obstacles(0.1, np.array([[s.x, s.y, 0.3]]))
    # it arrives after 3 s; still then for 3 s (a walker again: its points were moving), plus the
    # static classification and the report delay: about 8 s; nothing before
    assert reported_at and 6.0 <= reported_at[0] <= 9.0


def test_inside_half_the_margin_no_command_brings_the_agv_closer_to_a_mover() -> None:
    # two robots nose to nose, 5 mm apart, each turning and creeping to find a way out: no
    # admissible command may close the gap within its control period (1 mm of slack a cycle
    # had let them touch: 4-robot swap on paper25, seed 33)
    from services.local_dwa.evaluate import evaluate
    from services.local_dwa.rollout import ObstacleModel
    from services.local_dwa.subtargets import SubTargets
    from services.local_dwa.window import dynamic_window

    p, r = DWAParams(), 0.3
    x0, gap0 = 5.0, 0.005
    peer = np.array([[x0 + 2 * r + gap0, 7.5, 0.0, 0.0, r]])
    leg = SubTargets(np.array([[x0, 7.5], [13.0, 7.5]]), p).leg()
    for heading in (0.0, 0.4, -1.5, 2.0):  # facing it, at an angle, across, away
        for v0 in (0.0, 0.02):
            win = dynamic_window(v0, 0.0, p)
            ev = evaluate(x0, 7.5, heading, v0, 0.0, win, leg, ObstacleModel(_open()), r, p, 0.0, peer)
            adm = np.flatnonzero(ev.admissible)
            assert len(adm)  # braking and turning stay admissible
            gap = np.hypot(ev.xs[adm, 0] - peer[0, 0], ev.ys[adm, 0] - peer[0, 1]) - 2 * r
            assert (gap >= gap0 - 1e-5).all(), (heading, v0, gap.min())
