import math

import numpy as np
import pytest

from services.core.grid import Grid
from sim import CellObstacle, DiscObstacle, SimParams, Simulator, World


def open_world(w=20, h=10, obstacles=()):
    return World(Grid(np.zeros((h, w), bool)), obstacles)


def test_robot_stops_at_a_wall_and_one_collision_is_counted():
    b = np.zeros((5, 10), bool)
    b[:, 6] = True  # wall: x in [6, 7)
    sim = Simulator(World(Grid(b)), SimParams(), robots={"a": (3.0, 2.5, 0.0)})
    for _ in range(200):
        sim.step({"a": (1.0, 0.0)})
    s = sim.state("a")
    assert len(sim.collisions) == 1
    assert sim.collisions[0].other == "world"
    assert s.v == 0.0
    assert 6.0 - 0.3 - 0.03 < s.x < 6.0 - 0.3  # stopped at the last free sub-step, not inside
    assert sim.clearance("a") >= 0.0


def test_fast_pass_by_a_thin_obstacle_is_not_tunnelled():
    # 5 m per step past a 2 cm disc: only the sub-steps can see it
    p = SimParams(v_max=50.0, a_v=1000.0, robot_radius=0.2)
    world = open_world(obstacles=[DiscObstacle(x=10.0, y=5.15, r=0.01)])
    sim = Simulator(world, p, robots={"a": (2.0, 5.0, 0.0)})
    for _ in range(5):
        sim.step({"a": (50.0, 0.0)})
    assert len(sim.collisions) == 1
    assert sim.state("a").x < 10.0
    # the same run offset by 0.25 m sideways passes freely (0.2 + 0.01 < 0.25 - 0.15 ... no contact)
    sim = Simulator(world, p, robots={"a": (2.0, 4.7, 0.0)})
    for _ in range(3):
        sim.step({"a": (50.0, 0.0)})
    assert sim.collisions == [] and sim.state("a").x > 12.0


def test_thin_cell_obstacle_is_not_tunnelled_either():
    p = SimParams(v_max=30.0, a_v=1000.0, robot_radius=0.2)
    sim = Simulator(open_world(obstacles=[CellObstacle(i=9, j=5)]), p, robots={"a": (1.0, 5.5, 0.0)})
    for _ in range(6):
        sim.step({"a": (30.0, 0.0)})
    assert len(sim.collisions) == 1 and 8.5 < sim.state("a").x < 8.8


def test_robots_are_obstacles_to_each_other():
    sim = Simulator(open_world(), SimParams(), robots={"a": (5.0, 5.0, 0.0), "b": (7.0, 5.0, math.pi)})
    for _ in range(150):
        sim.step({"a": (1.0, 0.0), "b": (1.0, 0.0)})
    assert {c.robot for c in sim.collisions} == {"a", "b"}
    assert {c.other for c in sim.collisions} == {"a", "b"}
    a, b = sim.state("a"), sim.state("b")
    assert math.hypot(a.x - b.x, a.y - b.y) >= 0.6 - 1e-9


def test_watchdog_brakes_to_a_stop_within_v2_over_2a():
    p = SimParams()
    sim = Simulator(open_world(60, 5), p, robots={"a": (1.0, 2.5, 0.0)})
    while sim.state("a").v < 1.0 - 1e-9:
        sim.step({"a": (1.0, 0.0)})
    x_last_cmd = sim.state("a").x
    held = 0
    while True:
        x_brake = sim.state("a").x  # pose when the step that brakes begins
        sim.step({})  # commands stop arriving: the last one holds until the timeout
        if sim.braking("a"):
            break
        held += 1
        assert sim.state("a").v == pytest.approx(1.0)
    assert (held + 1) * p.dt == pytest.approx(p.cmd_timeout)  # the last commanded step + held ones
    for _ in range(100):
        sim.step()
    s = sim.state("a")
    assert s.v == 0.0 and s.w == 0.0
    stop = s.x - x_brake
    assert 2.0 < stop <= 1.0**2 / (2 * p.a_v) + 1e-9  # discrete braking: 2.4 m <= 2.5 m bound
    assert x_brake - x_last_cmd > 0.3  # the latched command drove during the timeout
    # a fresh command ends the braking
    sim.step({"a": (0.5, 0.0)})
    assert not sim.braking("a") and sim.state("a").v > 0


def test_bad_setup_is_rejected_clearly():
    world = open_world(obstacles=[CellObstacle(i=3, j=3)])
    with pytest.raises(ValueError, match="overlaps an obstacle"):
        Simulator(world, robots={"a": (3.5, 3.5, 0.0)})
    with pytest.raises(ValueError, match="overlaps"):
        Simulator(world, robots={"a": (0.1, 5.0, 0.0)})  # footprint off the map edge
    sim = Simulator(world, robots={"a": (1.5, 1.5, 0.0)})
    with pytest.raises(KeyError, match="unknown robot"):
        sim.step({"b": (1.0, 0.0)})
    with pytest.raises(KeyError, match="unknown robot"):
        sim.state("b")
    with pytest.raises(ValueError, match=r"command for robot 'a' must be \(v, w\)"):
        sim.step({"a": (1.0,)})
    assert sim.k == 0  # nothing moved


def test_deterministic_noisy_odometry_for_a_seed():
    p = SimParams(odom_noise_xy=0.05, odom_noise_theta=0.01)

    def run(seed):
        sim = Simulator(open_world(), p, robots={"a": (2.0, 2.0, 0.0)}, seed=seed)
        out = []
        for _ in range(20):
            sim.step({"a": (1.0, 0.1)})
            out.append(sim.odometry("a"))
        return out, sim.state("a")

    (o1, s1), (o2, s2), (o3, _) = run(1), run(1), run(2)
    assert o1 == o2 and s1 == s2 and o1 != o3
    assert o1[-1] != s1 and abs(o1[-1].x - s1.x) < 0.3
    # without noise the odometry is the true state
    sim = Simulator(open_world(), robots={"a": (2.0, 2.0, 0.0)})
    sim.step({"a": (1.0, 0.0)})
    assert sim.odometry("a") == sim.state("a")
    assert sim.k == 1 and sim.t == pytest.approx(0.1)


def test_moving_disc_bounces_and_is_seen_and_hit():
    from sim import MovingDisc, RangeSensor, SensorParams

    world = open_world(10, 4, obstacles=[MovingDisc(x=8.0, y=2.0, r=0.3, vx=1.0, vy=0.0)])
    sim = Simulator(world, SimParams(), robots={"a": (1.0, 2.0, 0.0)})
    xs = []
    for _ in range(40):
        sim.step({})
        xs.append(float(world.movers[0, 0]))
    # it reached the east edge (x = 10 - 0.3), bounced and came back west
    assert max(xs) <= 9.7 + 1e-9 and max(xs) > 9.5
    assert xs[-1] < xs[-10] and world.movers[0, 3] < 0
    scan = RangeSensor(SensorParams(max_range=20.0)).scan(world, 1.0, 2.0, 0.0)
    ahead = int(np.argmin(np.abs(scan.angles)))
    assert scan.ranges[ahead] == pytest.approx(xs[-1] - 0.3 - 1.0)
    # it bounces off the robot rather than running into it; the robot driving into it collides
    for _ in range(200):
        sim.step({"a": (1.0, 0.0)})
    assert len(sim.collisions) >= 1
    s = sim.state("a")
    assert np.hypot(s.x - world.movers[0, 0], s.y - world.movers[0, 1]) >= 0.6 - 1e-9
