"""Stations and the task stream (sim/tasks.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from services.core.grid import inflate
from services.global_planner import load_map
from sim.obstacles import goal_reachable
from sim.tasks import (
    DROP,
    PICK,
    StationError,
    Stations,
    TaskStream,
    load_stations,
    stations_for,
    stations_from_map,
)

R = 0.3  # [m] the AGV's radius


@pytest.fixture(scope="module")
def warehouse():
    return load_map("warehouse-10-20-10-2-1")


@pytest.fixture(scope="module")
def wh_stations(warehouse):
    return stations_from_map(warehouse, R)


def _cell(grid, p):
    i, j = grid.world_to_cell(*p)
    return i, j


def test_warehouse_stations_are_free_distinct_reachable_cell_centres(warehouse, wh_stations) -> None:
    st = wh_stations
    pts = st.picks + st.drops + st.parking
    assert len(pts) == len(set(pts))  # no point is two stations
    free = ~inflate(warehouse.blocked, R, warehouse.resolution)
    for p in pts:
        i, j = _cell(warehouse, p)
        assert free[j, i], p
        assert warehouse.cell_center(i, j) == pytest.approx(p)
    for p in pts[1:]:
        assert goal_reachable(warehouse, [], pts[0], p, R), p
    assert len(st.parking) >= 10 and len(st.drops) >= 10 and len(st.picks) >= 100


def test_warehouse_picks_are_in_aisles_beside_shelves_and_drops_in_the_open_ends(
    warehouse, wh_stations
) -> None:
    b = warehouse.blocked
    for p in wh_stations.picks:
        i, j = _cell(warehouse, p)
        # a one-cell aisle: blocked on both sides, across it
        assert (b[j - 1, i] and b[j + 1, i]) or (b[j, i - 1] and b[j, i + 1]), p
        assert 26 <= i <= 135, p  # between the shelf blocks, not in the open areas
    xs = sorted({x for x, _ in wh_stations.drops})
    assert xs == [3.5, 157.5]  # three cells in from the left and right walls
    for x, _ in wh_stations.parking:
        assert x < 26 or x > 135  # in the open areas
    park = np.asarray(wh_stations.parking)
    gaps = np.hypot(*(park[:, None, :] - park[None, :, :]).transpose(2, 0, 1))
    assert gaps[~np.eye(len(park), dtype=bool)].min() >= 2.0


def test_paper25_gets_spread_out_stations_by_the_generic_rule() -> None:
    grid = load_map("paper25")
    st = stations_from_map(grid, R)
    pts = st.picks + st.drops + st.parking
    assert st.picks and st.drops and len(st.parking) >= 2
    assert len(pts) == len(set(pts))
    arr = np.asarray(pts)
    gaps = np.hypot(*(arr[:, None, :] - arr[None, :, :]).transpose(2, 0, 1))
    assert gaps[~np.eye(len(arr), dtype=bool)].min() >= 3.0
    assert all(goal_reachable(grid, [], pts[0], p, R) for p in pts)


# -- the stream -----------------------------------------------------------------------------------
def _run(stream: TaskStream, robots: list[str], n: int, reached=lambda k: True) -> list[tuple]:
    out = []
    for k in range(n):
        r = robots[k % len(robots)]
        if stream.current(r) is not None:
            stream.end_goal(r, reached(k))
        out.append((r, *stream.next_goal(r)))
    return out


def test_the_stream_is_deterministic_per_seed(wh_stations) -> None:
    ids = ["agv1", "agv2", "agv3"]
    a = _run(TaskStream(wh_stations, ids, seed=7), ids, 60)
    b = _run(TaskStream(wh_stations, ids, seed=7), ids, 60)
    c = _run(TaskStream(wh_stations, ids, seed=8), ids, 60)
    assert a == b
    assert a != c


def test_each_robot_alternates_pick_and_drop_of_one_task(wh_stations) -> None:
    stream = TaskStream(wh_stations, ["agv1"], seed=1)
    seq = _run(stream, ["agv1"], 10)
    assert [k for *_, k, _ in seq] == [PICK, DROP] * 5
    assert [t for *_, t in seq] == [f"agv1-t{n}" for n in (1, 1, 2, 2, 3, 3, 4, 4, 5, 5)]
    picks, drops = set(wh_stations.picks), set(wh_stations.drops)
    for _, x, y, kind, _ in seq:
        assert (x, y) in (picks if kind == PICK else drops)


def test_a_failed_pick_or_drop_abandons_the_task(wh_stations) -> None:
    stream = TaskStream(wh_stations, ["agv1"], seed=1)
    assert stream.next_goal("agv1")[2:] == (PICK, "agv1-t1")
    stream.end_goal("agv1", reached=False)
    assert stream.next_goal("agv1")[2:] == (PICK, "agv1-t2")
    stream.end_goal("agv1", reached=True)
    assert stream.next_goal("agv1")[2:] == (DROP, "agv1-t2")
    stream.end_goal("agv1", reached=False)
    assert stream.next_goal("agv1")[2:] == (PICK, "agv1-t3")


def test_two_robots_are_never_sent_to_the_same_station_at_once() -> None:
    # few stations, many robots: a free choice would often collide
    st = Stations(picks=[(1.5, 1.5), (5.5, 1.5), (9.5, 1.5)], drops=[(1.5, 9.5), (5.5, 9.5), (9.5, 9.5)],
                  parking=[(3.5, 5.5)])  # fmt: skip
    ids = ["agv1", "agv2", "agv3"]
    stream = TaskStream(st, ids, seed=3)
    for k in range(300):
        r = ids[(k * 7) % 3]
        if stream.current(r) is not None:
            stream.end_goal(r, reached=k % 5 != 0)
        stream.next_goal(r)
        held = [(g.x, g.y) for g in (stream.current(q) for q in ids) if g is not None]
        assert len(held) == len(set(held)), (k, held)


def test_the_stream_needs_a_station_for_every_robot() -> None:
    st = Stations(picks=[(1.5, 1.5)], drops=[(5.5, 5.5), (7.5, 7.5)], parking=[])
    with pytest.raises(StationError, match="2 robots need at least 2 picks and 2 drops, got 1 and 2"):
        TaskStream(st, ["agv1", "agv2"])
    with pytest.raises(KeyError, match="robot 'agv9' is not in this task stream"):
        TaskStream(st, ["agv1"]).next_goal("agv9")


# -- station files --------------------------------------------------------------------------------
def _write(tmp_path, doc) -> str:
    p = tmp_path / "stations.json"
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return str(p)


def test_a_stations_file_loads_and_parking_defaults_to_the_maps(tmp_path) -> None:
    grid = load_map("paper25")
    path = _write(tmp_path, {"picks": [[1.5, 1.5], [10, 1.5]], "drops": [[23.5, 23.5]]})
    st = stations_for(path, grid, R)
    assert st.picks == [(1.5, 1.5), (10.0, 1.5)] and st.drops == [(23.5, 23.5)]
    assert st.parking == stations_from_map(grid, R).parking
    assert stations_for("auto", grid, R) == stations_from_map(grid, R)


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ("{not json", "not JSON"),
        ("[1, 2]", "expected an object with picks, drops and parking"),
        ({"picks": [[1.5, 1.5]], "drops": [[2.5, 1.5]], "bays": []}, r"unknown keys \['bays'\]"),
        ({"drops": [[2.5, 1.5]]}, "no 'picks' list"),
        ({"picks": [], "drops": [[2.5, 1.5]]}, "'picks' must be a non-empty list"),
        ({"picks": [[1.5]], "drops": [[2.5, 1.5]]}, r"picks\[0\] must be \[x, y\] in metres, got \[1.5\]"),
        ({"picks": [[1.5, "a"]], "drops": [[2.5, 1.5]]}, r"picks\[0\] must be \[x, y\]"),
        ({"picks": [[1.5, 1.5]], "drops": [[2.5, 1.5], [30, 2]]}, r"drops\[1\] \(30, 2\) is off the map"),
        ({"picks": [[3.5, 3.5]], "drops": [[2.5, 1.5]]}, r"picks\[0\] \(3.5, 3.5\) is inside an obstacle"),
    ],
)
def test_bad_stations_files_say_what_is_wrong(tmp_path, doc, message) -> None:
    grid = load_map("paper25")
    path = _write(tmp_path, doc)
    with pytest.raises(StationError, match=message):
        load_stations(path, grid, R)


def test_a_missing_stations_file_is_a_station_error(tmp_path) -> None:
    with pytest.raises(StationError, match="cannot read the stations file"):
        load_stations(tmp_path / "nope.json", load_map("paper25"), R)


def test_a_station_too_close_to_a_wall_for_the_robot_is_refused(tmp_path) -> None:
    grid = load_map("paper25")
    # (3.5, 2.5): a free cell right below a block; a disc of 0.3 m fits there, one of 0.6 m not
    path = _write(tmp_path, {"picks": [[3.5, 2.5]], "drops": [[23.5, 23.5]]})
    assert load_stations(path, grid, 0.3).picks == [(3.5, 2.5)]
    with pytest.raises(StationError, match=r"picks\[0\] \(3.5, 2.5\) is too close to an obstacle"):
        load_stations(path, grid, 0.6)
