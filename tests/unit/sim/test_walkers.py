"""Walkers (issue #11): people-like moving obstacles on routes through the free space."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from services.core.grid import Grid
from services.global_planner import load_map
from sim import MovingDisc, RangeSensor, Scenario, SensorParams, SimParams, Simulator, Walker, World
from sim.obstacles import ScenarioError, load_scenario, random_walkers, save_scenario
from sim.walkers import PERSONAL_SPACE

DT = 0.1  # [s] the simulator's step (SimParams.dt)


def open_grid(w: int = 20, h: int = 10) -> Grid:
    return Grid(np.zeros((h, w), bool))


def static_clearance(world: World, state: np.ndarray) -> np.ndarray:
    """[m] each mover's distance to the static world minus its radius (< 0: overlap)."""
    return world.distance(state[:, :2], reach=2.0, movers=False) - state[:, 2]


def pair_gaps(state: np.ndarray) -> np.ndarray:
    d = np.hypot(state[:, None, 0] - state[None, :, 0], state[:, None, 1] - state[None, :, 1])
    d -= state[:, None, 2] + state[None, :, 2]
    d[np.diag_indices(len(state))] = np.inf
    return d


# -- wandering ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "start", "goal", "count"),
    [("paper25", (1.5, 1.5), (23.5, 23.5), 15), ("warehouse", (1.5, 1.5), (150.5, 50.5), 15)],
)
def test_wandering_walkers_stay_in_free_space_apart_and_keep_walking(name, start, goal, count) -> None:
    grid = load_map(name)
    walkers = random_walkers(grid, None, count, seed=4, start_xy=start, goal_xy=goal, speed_range=(0.3, 1.0))
    assert len(walkers) == count
    assert all(0.3 <= w.speed <= 1.0 and w.mode == "wander" for w in walkers)
    assert all(min(math.dist((w.x, w.y), q) for q in (start, goal)) >= 2.0 + w.r for w in walkers)
    world = World(grid, walkers)
    speeds = np.array([w.speed for w in walkers])
    robot = np.array([[*start, 0.3]])
    prev = world.movers_state()
    travelled = np.zeros(count)
    at_speed = 0
    for _ in range(1500):  # 150 s
        world.move_obstacles(DT, robot)
        st = world.movers_state()
        assert static_clearance(world, st).min() >= -1e-9
        assert pair_gaps(st).min() >= -1e-9
        assert (np.hypot(st[:, 0] - robot[0, 0], st[:, 1] - robot[0, 1]) >= st[:, 2] + 0.3 - 1e-9).all()
        step = np.hypot(*(st[:, :2] - prev[:, :2]).T)
        assert (step <= speeds * DT + 1e-9).all()  # never faster than its own speed
        # the velocity is the true displacement over the step
        np.testing.assert_allclose(np.hypot(st[:, 3], st[:, 4]), step / DT, atol=1e-9)
        at_speed += int(np.isclose(step, speeds * DT).sum())
        travelled += step
        prev = st
    # they walk, at their speed most of the time (short steps end a leg, waits for each other)
    assert (travelled >= 0.3 * speeds * 150.0).all(), travelled / (speeds * 150.0)
    assert at_speed >= 0.6 * 1500 * count
    # they go places: far from where they started, somewhere in the course of the run
    assert np.hypot(*(prev[:, :2] - [(w.x, w.y) for w in walkers]).T).max() > 3.0


def test_a_walker_waits_for_a_robot_parked_on_its_path_and_resumes_when_it_leaves() -> None:
    walker = Walker(x=3.0, y=5.0, speed=1.0, waypoints=[(15.0, 5.0)], patience=100.0)
    world = World(open_grid(), [walker])
    sim = Simulator(world, SimParams(), robots={"agv": (9.0, 5.0, math.pi / 2)})
    xs = []
    for _ in range(100):  # 10 s parked
        sim.step({"agv": (0.0, 0.0)})
        st = world.movers_state()[0]
        assert math.hypot(st[0] - 9.0, st[1] - 5.0) >= 0.6 + PERSONAL_SPACE - 1e-9  # keeps its distance
        xs.append(st[0])
    # standing still, in front, a personal distance away
    assert xs[-1] == xs[-30] and xs[-1] == pytest.approx(9.0 - 0.6 - PERSONAL_SPACE, abs=0.1)
    assert world.movers_state()[0, 3:].tolist() == [0.0, 0.0]
    for _ in range(40):  # the robot drives away north
        sim.step({"agv": (0.5, 0.0)})
    for _ in range(100):
        sim.step({"agv": (0.0, 0.0)})
    assert world.movers_state()[0, :2] == pytest.approx([15.0, 5.0])
    assert sim.collisions == []


def test_a_walker_with_patience_gives_a_blocked_waypoint_up() -> None:
    # two walkers head-on in a corridor one walker wide: without patience both would wait forever
    b = np.ones((5, 20), bool)
    b[2, 1:19] = False
    a = Walker(x=3.5, y=2.5, speed=0.8, waypoints=[(16.5, 2.5), (1.5, 2.5)], patience=1.0)
    c = Walker(x=16.5, y=2.5, speed=0.8, waypoints=[(3.5, 2.5), (18.5, 2.5)], patience=1.0)
    world = World(Grid(b), [a, c])
    xs = []
    for _ in range(300):
        world.move_obstacles(DT, np.zeros((0, 3)))
        st = world.movers_state()
        assert pair_gaps(st).min() >= -1e-9
        xs.append(st[:, 0].copy())
    xa = np.array(xs)[:200, 0]  # the first meeting (they meet again on the way back)
    top = int(np.argmax(xa))
    assert 8.0 < xa[top] < 10.0  # they met in the middle and waited ...
    assert xa[top:].min() < 2.0  # ... then the first walker turned back to its next waypoint, x = 1.5


# -- crossing ----------------------------------------------------------------------------------
def test_crossing_walkers_walk_back_and_forth_across_the_route() -> None:
    grid = open_grid(30, 20)
    route = np.array([[2.0, 10.0], [28.0, 10.0]])
    walkers = random_walkers(grid, route, 5, seed=7, start_xy=(2.0, 10.0), goal_xy=(28.0, 10.0), mode="cross")
    assert len(walkers) == 5
    for w in walkers:
        (ax, ay), (bx, by) = w.waypoints
        assert ax == pytest.approx(bx)  # perpendicular to the route
        assert min(ay, by) <= 10.0 - (0.3 + w.r + 0.2) and max(ay, by) >= 10.0 + (0.3 + w.r + 0.2)
        assert 3.0 - 1e-9 <= abs(ay - by) <= 6.0 + 1e-9
    world = World(grid, walkers)
    side = []
    for _ in range(400):
        world.move_obstacles(DT, np.zeros((0, 3)))
        side.append(np.sign(world.movers_state()[:, 1] - 10.0))
    crossings = (np.diff(np.array(side), axis=0) != 0).sum(axis=0)
    assert (crossings >= 4).all(), crossings  # 40 s: across and back, at least twice


def test_crossing_segments_are_cut_where_the_static_world_begins() -> None:
    b = np.zeros((20, 30), bool)
    b[12:, :] = True  # a wall 2 m above the route
    grid = Grid(b)
    route = np.array([[2.0, 10.0], [28.0, 10.0]])
    walkers = random_walkers(grid, route, 4, seed=1, start_xy=(2.0, 10.0), goal_xy=(28.0, 10.0), mode="cross")
    world = World(grid, walkers)
    for w in walkers:
        top = max(y for _, y in w.waypoints)
        assert 12.0 - w.r - 0.1 - 1e-9 <= top <= 12.0 - w.r - 0.05 + 1e-9
        assert world.segment_clear(*w.waypoints[0], *w.waypoints[1], w.r)


# -- ground truth, sensing, determinism, files ------------------------------------------------
def test_movers_state_lists_moving_discs_then_walkers_and_sensors_see_walkers() -> None:
    obstacles = [
        Walker(x=6.0, y=5.0, speed=0.5, waypoints=[(6.0, 8.0)]),
        MovingDisc(x=15.0, y=2.0, r=0.4, vx=0.5),
    ]
    world = World(open_grid(), obstacles)
    world.move_obstacles(DT, np.zeros((0, 3)))
    st = world.movers_state()
    assert st.shape == (2, 5)
    assert st[0].tolist() == pytest.approx([15.05, 2.0, 0.4, 0.5, 0.0])
    assert st[1].tolist() == pytest.approx([6.0, 5.05, 0.3, 0.0, 0.5])
    assert world.moves and not World(open_grid()).moves
    scan = RangeSensor(SensorParams(max_range=20.0)).scan(world, 2.0, 5.05, 0.0)
    ahead = int(np.argmin(np.abs(scan.angles)))
    assert scan.ranges[ahead] == pytest.approx(6.0 - 0.3 - 2.0)


def _run(obstacles, steps: int = 300) -> list[np.ndarray]:
    world = World(load_map("paper25"), obstacles)
    sim = Simulator(world, SimParams(), robots={"agv": (1.5, 1.5, math.pi / 4)}, seed=3)
    out = []
    for k in range(steps):
        sim.step({"agv": (0.4, 0.3 * math.sin(0.05 * k))})
        out.append(world.movers_state())
    return out


def test_same_seed_same_motion_and_a_scenario_file_replays_it_exactly(tmp_path: Path) -> None:
    grid = load_map("paper25")
    kw = {"start_xy": (1.5, 1.5), "goal_xy": (23.5, 23.5)}
    walkers = random_walkers(grid, None, 8, seed=11, **kw)
    assert random_walkers(grid, None, 8, seed=11, **kw) == walkers
    assert random_walkers(grid, None, 8, seed=12, **kw) != walkers
    f = tmp_path / "walkers.json"
    save_scenario(f, Scenario(map="paper25", start=(1.5, 1.5), goal=(23.5, 23.5), obstacles=list(walkers)))
    assert b'"kind": "walker"' in f.read_bytes()
    loaded = load_scenario(f).obstacles
    assert loaded == walkers
    a, b = _run(walkers), _run(loaded)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], a[-1])


@pytest.mark.parametrize(
    ("walker", "match"),
    [
        ('{"kind": "walker", "x": 1, "y": 1, "mode": "cross", "waypoints": [[1, 2]]}', "needs 2 waypoints"),
        ('{"kind": "walker", "x": 1, "y": 1, "mode": "run"}', "mode must be 'wander' or 'cross'"),
        ('{"kind": "walker", "x": 1, "y": 1, "speed": 0}', "finite speed > 0"),
    ],
)
def test_a_scenario_with_a_bad_walker_is_refused(tmp_path: Path, walker: str, match: str) -> None:
    f = tmp_path / "bad.json"
    f.write_text('{"map": "paper25", "obstacles": [' + walker + "]}")
    with pytest.raises(ScenarioError, match=r"bad\.json: \$\.obstacles\[0\]: .*" + match):
        load_scenario(f)


def test_random_walkers_refuses_bad_arguments() -> None:
    with pytest.raises(ValueError, match="walker mode must be"):
        random_walkers(open_grid(), None, 1, seed=0, start_xy=(1, 1), goal_xy=(2, 2), mode="run")
    with pytest.raises(ValueError, match="0 < speed lo <= hi"):
        random_walkers(open_grid(), None, 1, seed=0, start_xy=(1, 1), goal_xy=(2, 2), speed_range=(1.0, 0.5))


# -- the world builder -------------------------------------------------------------------------
def _world(argv: list[str]):
    from services.cli import build_parser
    from services.scenario import world_from_args

    return world_from_args(build_parser().parse_args(argv), [("agv1", None, None, None)])


def test_the_world_builder_places_wandering_and_crossing_walkers() -> None:
    cross = _world(["run", "--random-obstacles", "6", "--obstacle-kind", "walker-cross",
                    "--obstacle-speed", "0.4-0.9", "--seed", "3"])  # fmt: skip
    assert len(cross.obstacles) == 6
    assert all(isinstance(o, Walker) and o.mode == "cross" for o in cross.obstacles)
    assert all(0.4 <= o.speed <= 0.9 for o in cross.obstacles)
    assert len({o.speed for o in cross.obstacles}) == 6  # drawn per walker
    wander = _world(["run", "--random-obstacles", "5", "--obstacle-kind", "walker", "--obstacle-speed", ".7"])
    assert [(o.mode, o.speed, o.r) for o in wander.obstacles] == [("wander", 0.7, 0.3)] * 5
    assert cross.scenario().obstacles == cross.obstacles


def test_the_world_builder_refuses_a_speed_range_for_moving_discs() -> None:
    from services.scenario import WorldError, parse_speed

    with pytest.raises(WorldError, match="moving obstacles take one speed"):
        _world(["run", "--random-obstacles", "2", "--obstacle-kind", "moving", "--obstacle-speed", "0.3-0.5"])
    assert parse_speed("0.3-1.2") == (0.3, 1.2) and parse_speed("0.5") == (0.5, 0.5)
    for bad in ("0", "1.0-0.5", "fast", "1-2-3"):
        with pytest.raises(Exception, match="speed must be V or LO-HI"):
            parse_speed(bad)


def test_moving_obstacles_are_recorded_per_step(tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    from sim.recorder import ENTITY_MOVERS, Recorder

    world = World(open_grid(), [Walker(x=3.0, y=5.0, speed=1.0, waypoints=[(15.0, 5.0)])])
    path = tmp_path / "movers.rrd"
    with Recorder(["agv1"], path=str(path)) as rec:
        for k in range(7):
            world.move_obstacles(DT, np.zeros((0, 3)))
            rec.log_movers(k, k * DT, world.movers_state())
    rows = [c for c in RrdReader(path).stream() if c.entity_path == ENTITY_MOVERS]
    assert sum(c.num_rows for c in rows) == 7


def test_the_simulator_core_records_walkers_at_every_step_and_not_as_static_discs() -> None:
    from sim.core import RobotSpec, SimCore, log_world

    class Rec:
        def __init__(self) -> None:
            self.movers: list[tuple[int, np.ndarray]] = []
            self.static_discs: list[np.ndarray] = []

        def log_movers(self, k, t, state) -> None:
            self.movers.append((k, np.array(state)))

        def log_obstacle_discs(self, centers, radii) -> None:
            self.static_discs.append(np.array(centers))

        def __getattr__(self, name):
            return lambda *a, **kw: None

    grid = open_grid()
    obstacles = [Walker(x=3.0, y=5.0, speed=1.0, waypoints=[(15.0, 5.0)])]
    rec = Rec()
    core = SimCore(grid, obstacles, [RobotSpec("agv1", 1.0, 1.0, 0.0)], recorder=rec)
    assert core.world_moves
    log_world(rec, grid, obstacles)
    core.start()
    for _ in range(3):
        core.advance({})
    assert rec.static_discs == []
    assert [k for k, _ in rec.movers] == [0, 1, 2, 3]
    assert [float(s[0, 0]) for _, s in rec.movers] == pytest.approx([3.0, 3.1, 3.2, 3.3])
