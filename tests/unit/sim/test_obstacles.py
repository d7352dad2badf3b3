import json

import numpy as np
import pytest
from scipy import ndimage

from services.core.grid import Grid
from services.global_planner import load_map
from sim import (
    CellObstacle,
    DiscObstacle,
    MovingDisc,
    Scenario,
    ScenarioError,
    goal_reachable,
    load_scenario,
    random_obstacles,
    save_scenario,
)
from sim.obstacles import blocked_with

START, GOAL = (1.5, 1.5), (23.5, 23.5)
ROUTE = np.array([[1.5, 1.5], [9.5, 1.5], [9.5, 14.5], [23.5, 23.5]])


def place(seed, **kw):
    grid = load_map("paper25")
    kw.setdefault("count", 15)
    return grid, random_obstacles(grid, ROUTE, seed=seed, start_xy=START, goal_xy=GOAL, **kw)


def test_seeded_placement_near_the_route_never_near_start_goal_or_on_the_map():
    grid, obs = place(7)
    assert obs == place(7)[1] and obs != place(8)[1]
    assert len(obs) == 15
    cells = np.array([[o.i, o.j] for o in obs])
    assert not grid.blocked[cells[:, 1], cells[:, 0]].any()
    assert len({(o.i, o.j) for o in obs}) == 15
    centres = grid.cells_to_world(cells)
    for p in (START, GOAL):
        assert (np.hypot(*(centres - p).T) - 0.5 >= 2.0 - 1e-9).all()
    # near the route: within spread (1 m) + half a cell of some route point
    seg = np.concatenate([np.linspace(a, b, 200) for a, b in zip(ROUTE[:-1], ROUTE[1:], strict=True)])
    near = np.hypot(centres[:, None, 0] - seg[None, :, 0], centres[:, None, 1] - seg[None, :, 1]).min(axis=1)
    assert (near <= np.sqrt(2) * 1.5 + 1e-9).all()


def test_start_is_never_enclosed():
    b = np.zeros((7, 7), bool)
    b[:, 2] = True
    b[3, 2] = False  # the start's room is columns 0-1 (14 cells) plus its one door, cell (2, 3)
    grid = Grid(b)
    route = np.array([[0.5, 0.5], [0.5, 3.5], [6.5, 3.5], [6.5, 6.5]])
    for seed in range(10):
        obs = random_obstacles(
            grid,
            route,
            6,
            seed=seed,
            start_xy=(0.5, 0.5),
            goal_xy=(6.5, 6.5),
            keep_out=0.5,
            min_start_region=16,
            spread=1.0,
        )
        assert obs  # there is room on the far side
        # blocking the door would leave the start 14 cells: never done
        assert CellObstacle(i=2, j=3) not in obs
        assert goal_reachable(grid, obs, (0.5, 0.5), (2.5, 3.5), 0.3)
        free = ~blocked_with(grid, obs)
        lab, _ = ndimage.label(free)
        assert (lab == lab[0, 0]).sum() >= 16


def test_reachability_sees_a_blocked_passage_and_discs():
    b = np.ones((3, 7), bool)
    b[1, :] = False  # a one-cell corridor
    grid = Grid(b)
    assert goal_reachable(grid, [], (0.5, 1.5), (6.5, 1.5), 0.3)
    assert not goal_reachable(grid, [CellObstacle(i=3, j=1)], (0.5, 1.5), (6.5, 1.5), 0.3)
    assert not goal_reachable(grid, [DiscObstacle(x=3.5, y=1.5, r=0.2)], (0.5, 1.5), (6.5, 1.5), 0.3)
    assert not goal_reachable(grid, [], (0.5, 1.5), (6.5, 1.5), 0.6)  # too wide for the corridor


def test_discs_of_a_given_size(tmp_path):
    grid, obs = place(3, kind="disc", size=0.4, count=8)
    assert len(obs) == 8 and all(isinstance(o, DiscObstacle) and o.r == 0.4 for o in obs)
    _, movers = place(3, kind="moving", size=0.3, speed=0.5, count=5)
    assert len(movers) == 5 and all(isinstance(o, MovingDisc) for o in movers)
    assert all(np.hypot(o.vx, o.vy) == pytest.approx(0.5) for o in movers)
    with pytest.raises(ValueError, match="kind"):
        place(3, kind="triangle")


def test_scenario_round_trip_and_bad_files(tmp_path):
    _, obs = place(5, count=6)
    sc = Scenario(
        map="paper25",
        start=START,
        goal=GOAL,
        seed=5,
        reachable=True,
        obstacles=[*obs, DiscObstacle(x=3.0, y=7.0, r=0.3), MovingDisc(x=5.0, y=5.0, r=0.2, vx=0.1)],
    )
    f = tmp_path / "s.json"
    save_scenario(f, sc)
    assert load_scenario(f) == sc
    doc = json.loads(f.read_text())
    doc["obstacles"][2]["i"] = "three"
    f.write_text(json.dumps(doc))
    with pytest.raises(ScenarioError, match=r"s\.json.*\$\.obstacles\[2\]\.i"):
        load_scenario(f)
    doc["obstacles"][2]["i"] = 3
    doc["obstacles"][6]["r"] = -1.0
    f.write_text(json.dumps(doc))
    with pytest.raises(ScenarioError, match=r"s\.json: \$\.obstacles\[6\]: disc"):
        load_scenario(f)
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.json")
