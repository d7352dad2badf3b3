"""The controlled cells the traffic layer and every DWA share: lanes, mouths, and the pockets
of open space between lane mouths that are too small for one robot to get past another."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.core.junctions import traffic_cells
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
