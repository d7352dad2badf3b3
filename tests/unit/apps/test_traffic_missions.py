"""Fleets in one-cell aisles, in process (the stack's cores with the traffic layer)."""

from __future__ import annotations

import math
from pathlib import Path as FsPath

import numpy as np

from services.core.lanes import lane_cells
from services.global_planner import load_map
from services.runner import InProcessStack
from sim.core import RobotSpec

DATA = FsPath(__file__).resolve().parents[2] / "data"


def _run(grid, robots, goals, max_time=300.0):
    stack = InProcessStack(grid, robots, traffic=True, max_time=max_time)
    for rid, xy in goals.items():
        stack.goal(rid, xy, f"m-{rid}")
    stack.drive()
    return stack, {r.robot_id: r for r in stack.sim.results}


def _in_lanes(grid, trace) -> np.ndarray:
    lane, _ = lane_cells(grid, 0.3)
    ij = grid.world_to_cells(np.column_stack([trace.x, trace.y]))
    return lane[ij[:, 1], ij[:, 0]]


def _gaps(res) -> float:
    ids = sorted(res)
    out = math.inf
    for a in range(len(ids)):
        for b in range(a + 1, len(ids)):
            ta, tb = res[ids[a]].trace, res[ids[b]].trace
            n = min(len(ta.x), len(tb.x))
            d = np.hypot(np.subtract(ta.x[:n], tb.x[:n]), np.subtract(ta.y[:n], tb.y[:n])) - 0.6
            out = min(out, float(d.min()))
    return out


def test_two_agvs_head_on_in_a_one_cell_corridor_take_turns_and_never_meet_inside_it() -> None:
    grid = load_map(str(DATA / "corridor.map"))
    robots = [RobotSpec("agv1", 2.5, 3.5, 0.0), RobotSpec("agv2", 19.5, 3.5, math.pi)]
    stack, res = _run(grid, robots, {"agv1": (19.5, 2.5), "agv2": (2.5, 4.5)})
    for r in res.values():
        assert r.metrics.reached, (r.robot_id, r.metrics.status, r.metrics.reason)
        assert r.metrics.collisions == 0
    assert _gaps(res) > 0.0
    # they were never in the corridor together: one waited outside it for the other
    a, b = _in_lanes(grid, res["agv1"].trace), _in_lanes(grid, res["agv2"].trace)
    n = min(len(a), len(b))
    assert a.any() and b.any() and not (a[:n] & b[:n]).any()
    assert stack.traffic.core.counters.waits >= 1
    assert np.array_equal(stack.planner.planner.grid.blocked, grid.blocked)  # robots never on the map


def test_four_agvs_at_a_four_way_crossing_of_one_cell_corridors_all_get_through() -> None:
    grid = load_map(str(DATA / "crossing.map"))
    robots = [
        RobotSpec("agv1", 2.5, 12.5, 0.0),
        RobotSpec("agv2", 22.5, 12.5, math.pi),
        RobotSpec("agv3", 12.5, 2.5, math.pi / 2),
        RobotSpec("agv4", 12.5, 22.5, -math.pi / 2),
    ]
    goals = {"agv1": (22.5, 11.5), "agv2": (2.5, 13.5), "agv3": (11.5, 22.5), "agv4": (13.5, 2.5)}
    stack, res = _run(grid, robots, goals)
    assert set(res) == set(goals)
    for r in res.values():
        assert r.metrics.reached, (r.robot_id, r.metrics.status, r.metrics.reason)
        assert r.metrics.collisions == 0
    assert _gaps(res) > 0.0
    c = stack.traffic.core.counters
    assert c.resolved >= c.deadlocks  # every cycle of waiting robots was broken


def test_an_agv_parked_in_the_only_aisle_moves_out_of_the_way_and_comes_back() -> None:
    # agv1 ends its mission in the middle of the one-cell corridor, the only way between the two
    # rooms; agv2 must cross to the other room. The traffic layer sends the idle agv1 to a bay
    # off agv2's route (a mission the simulator starts), and back once agv2 has passed.
    from messages.traffic import is_move_mission

    grid = load_map(str(DATA / "corridor.map"))
    home = (10.5, 3.5)
    robots = [RobotSpec("agv1", 19.5, 4.5, math.pi), RobotSpec("agv2", 2.5, 2.5, 0.0)]
    stack = InProcessStack(grid, robots, traffic=True, max_time=300.0)
    stack.goal("agv1", home, "park")
    stack.drive()  # agv1 parks in the corridor (agv2 has no mission yet)
    stack.goal("agv2", (19.5, 2.5), "cross")
    stack.drive()
    by = {(r.robot_id, r.summary.mission_id): r for r in stack.sim.results}
    assert by[("agv1", "park")].metrics.reached
    cross = by[("agv2", "cross")].metrics
    assert cross.reached, (cross.status, cross.reason)
    moves = [r for r in stack.sim.results if r.robot_id == "agv1" and is_move_mission(r.summary.mission_id)]
    assert len(moves) >= 2 and all(m.metrics.reached for m in moves)  # out of the way, and back
    c = stack.traffic.core.counters
    assert c.moves >= 1 and c.returns >= 1
    st = stack.sim.sim.state("agv1")
    assert math.hypot(st.x - home[0], st.y - home[1]) < 0.5  # back where it was parked
    assert not stack.sim.sim.collisions
    # the bay was off agv2's way: while agv2 drove through the corridor agv1 stood outside it
    a, b = _in_lanes(grid, moves[0].trace), _in_lanes(grid, by[("agv2", "cross")].trace)
    assert not a[-1] and b.any()
