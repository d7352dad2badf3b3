"""The controlled cells the traffic layer and every DWA share: lanes, mouths, and the pockets
of open space between lane mouths that are too small for one robot to get past another."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.core.junctions import junction_groups, lane_sections, traffic_cells
from services.core.lanes import lane_cells
from services.global_planner import load_map

DATA = Path(__file__).resolve().parents[2] / "data"
R = 0.3


def test_paper25s_three_lane_junction_is_controlled() -> None:
    g = load_map("paper25")
    _, ctl = lane_cells(g, R)
    _, ctl2 = traffic_cells(g, R)
    # the free cell where the lanes from the north (x 11-12), the south-west (x 9-10) and the
    # east (y 14-15) meet
    assert not ctl[14, 11] and ctl2[14, 11]
    assert {(int(i), int(j)) for j, i in zip(*np.nonzero(ctl2 & ~ctl), strict=True)} == {(11, 14)}
    # it lies on long free runs (through the mouths), so no lane; only its corners touch lanes
    lane, _ = lane_cells(g, R)
    assert not lane[14, 11] and lane[13, 10]
    assert not (lane[13, 11] or lane[15, 11] or lane[14, 10] or lane[14, 12])


def test_rooms_and_the_warehouses_open_areas_stay_open_space() -> None:
    maps = (str(DATA / "corridor.map"), str(DATA / "crossing.map"), "warehouse")
    for g in map(load_map, maps):
        lane, ctl = lane_cells(g, R)
        lane2, ctl2 = traffic_cells(g, R)
        assert (lane2 == lane).all() and (ctl2 == ctl).all(), g.name


def _ids(g, cells) -> set[int]:
    return {i + j * g.width for i, j in cells}


def test_a_lane_cell_comes_with_the_cells_across_its_passage_and_a_junction_cell_with_its_junction() -> None:
    g = load_map("paper25")
    across = lane_sections(g, R)
    W = g.width
    assert across[11 + 17 * W] == (12 + 17 * W,)  # the lane from the north is two columns wide
    assert set(across[13 + 14 * W]) == _ids(g, [(13, 15)])  # the east passage two rows high
    groups = junction_groups(g, R)
    junction = _ids(g, [(9, 14), (10, 14), (11, 14), (12, 14), (11, 15), (12, 15)])
    assert {11 + 14 * W, *groups[11 + 14 * W]} == junction
    assert not (set(groups) & set(np.flatnonzero(lane_cells(g, R)[0].ravel()).tolist()))  # no lane cell


def test_one_cell_wide_aisles_and_their_crossings_have_no_groups() -> None:
    g = load_map("warehouse")  # every aisle one cell wide, every crossing one cell
    assert lane_sections(g, R) == {} and junction_groups(g, R) == {}
