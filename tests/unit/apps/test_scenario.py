"""One world for one seed: ``agv-nav run``, ``sim`` and ``demo`` build it with the same function."""

from __future__ import annotations

import pytest

from services.cli import build_parser
from services.scenario import WorldError, world_from_args
from sim.obstacles import load_scenario


def _world(argv: list[str], robots=()):
    return world_from_args(build_parser().parse_args(argv), robots)


@pytest.mark.parametrize("seed", [1, 3])
def test_run_and_sim_place_the_same_obstacles_and_heading(seed: int) -> None:
    run = _world(["run", "--random-obstacles", "10", "--seed", str(seed)], [("agv1", None, None, None)])
    sim_args = build_parser().parse_args(["sim", "--random-obstacles", "10", "--seed", str(seed),
                                          "--robot", "agv1:1.5,1.5"])  # fmt: skip
    sim = world_from_args(sim_args, [(r.robot_id, r.x, r.y, r.theta) for r in sim_args.robot])
    assert len(run.obstacles) == 10
    assert run.obstacles == sim.obstacles
    assert run.robots == sim.robots and run.goal == sim.goal and run.seed == sim.seed


def test_the_heuristic_changes_the_world_only_through_the_route() -> None:
    a = _world(["run", "--random-obstacles", "10", "--seed", "1"])
    b = _world(["run", "--random-obstacles", "10", "--seed", "1", "--heuristic", "euclidean"])
    assert a.obstacles != b.obstacles  # a different route to place them near (issue #10's pair)


def test_a_saved_world_replays_exactly_without_a_planner(tmp_path) -> None:
    f = tmp_path / "w.json"
    first = _world(["sim", "--random-obstacles", "6", "--seed", "2", "--save-scenario", str(f)])
    sc = load_scenario(f)
    assert sc.theta == pytest.approx(first.robots[0].theta) and len(sc.obstacles) == 6
    again = _world(["run", "--scenario", str(f), "--planner", "astar"])  # another planner: same world
    assert again.obstacles == first.obstacles and again.robots == first.robots


def test_random_obstacles_without_a_goal_off_paper25_is_a_clear_error() -> None:
    with pytest.raises(WorldError, match="needs a reachable --goal"):
        _world(["sim", "--map", "warehouse", "--random-obstacles", "3"])
    with pytest.raises(WorldError, match="unknown map format"):
        _world(["sim", "--map", "no-such-map"])
