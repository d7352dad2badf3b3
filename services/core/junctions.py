"""The cells the traffic layer controls: lanes, their mouths, and the pockets between them.

``services.core.lanes.lane_cells`` finds the one-robot passages by the free run through each
cell along the map's rows and columns, and controls the cells next to them (junctions, aisle
mouths). Where several passages meet in a small open place, a free cell can be next to none of
them (only diagonally) and still lie on long runs, which pass through the mouths: it is left as
open space. But a piece of open space narrower than a lane is no place where local avoidance
gets one robot past another: robots leaving three lanes there, each stopping "where its
footprint has left the lane", stood in it together, nose to nose, each in the way of the
lane the others needed (paper25's junction at (11, 14): the 4- and 6-robot swap stalls).

``traffic_cells`` therefore controls such pockets too: every 4-connected piece of uncontrolled
free cells whose extent along the rows or the columns is below the lane width. The traffic
layer reserves and every DWA stops by the same masks (both call this function).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from services.core.lanes import free_runs, lane_cells, lane_width_cells

__all__ = ["traffic_cells", "lane_sections", "junction_groups"]


def traffic_cells(grid, radius: float, margin: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``(lane, controlled)`` as ``lane_cells``, the controlled mask grown by the pockets of open
    space narrower than a lane (``2 * (2 radius) + margin``) along the rows or the columns."""
    lane, controlled = lane_cells(grid, radius, margin)
    free = ~np.asarray(grid.blocked, dtype=bool)
    need = lane_width_cells(grid, radius, margin)
    label, n = ndimage.label(free & ~controlled)  # 4-connected pieces of open space
    if n == 0:
        return lane, controlled
    small = np.zeros(n + 1, dtype=bool)
    for k, box in enumerate(ndimage.find_objects(label), start=1):
        rows, cols = box
        small[k] = min(rows.stop - rows.start, cols.stop - cols.start) < need
    return lane, controlled | small[label]


def lane_sections(grid, radius: float, margin: float = 1.0) -> dict[int, tuple[int, ...]]:
    """For each lane cell of a passage more than one cell wide, the other lane cells across it
    (cell ids ``i + j * width``): the free run along the row (a passage running along the
    columns) or the column (along the rows) that made it a lane.

    One robot fills a passage's width: a robot's disc in one column of a 2 m lane touches that
    column only, and the other column was another robot's to reserve, side by side with it or
    head-on (paper25's lanes are mostly two cells wide). The traffic layer therefore takes a lane
    cell together with the cells across it."""
    lane, _ = lane_cells(grid, radius, margin)
    free = ~np.asarray(grid.blocked, dtype=bool)
    need = lane_width_cells(grid, radius, margin)
    out: dict[int, set[int]] = {}
    # runs along a row (axis 1): the width of a passage along the columns; along a column (0):
    # of one along the rows. The lane cells of one such run are a passage's cross-section
    for axis in (1, 0):
        label, length = free_runs(free, axis)
        ids = np.flatnonzero((lane & (length > 1) & (length < need)).ravel())  # i + j * width
        runs = label.ravel()[ids]
        order = np.argsort(runs, kind="stable")
        ids, runs = ids[order], runs[order]
        for section in np.split(ids, np.flatnonzero(np.diff(runs)) + 1):
            members = section.tolist()
            for c in members:
                out.setdefault(c, set()).update(members)
    return {c: tuple(sorted(m - {c})) for c, m in out.items() if len(m) > 1}


def junction_groups(grid, radius: float, margin: float = 1.0) -> dict[int, tuple[int, ...]]:
    """For each cell of a small junction, the other cells of it (ids ``i + j * width``).

    A junction is a 4-connected piece of the controlled cells that are no lane cells (the
    mouths, the junctions and pockets of ``traffic_cells``); a small one is narrower than a lane
    along the rows or the columns and has more than one cell. One robot fills it: robots that
    each left their own lane into the same small junction (each "where its footprint has left
    the lane", each on a cell of its own) stood there nose to nose, each in the way of the lane
    the other needed (paper25's junction of three lanes at x 9-12, y 14-15). A one-cell
    junction (the Moving AI warehouse's aisle crossings) is every robot's one exit cell already."""
    lane, controlled = traffic_cells(grid, radius, margin)
    need = lane_width_cells(grid, radius, margin)
    label, _ = ndimage.label(controlled & ~lane)
    W = grid.width
    out: dict[int, tuple[int, ...]] = {}
    for k, (rows, cols) in enumerate(ndimage.find_objects(label), start=1):
        if min(rows.stop - rows.start, cols.stop - cols.start) >= need:
            continue
        jj, ii = np.nonzero(label[rows, cols] == k)
        ids = sorted(int(i + cols.start + (j + rows.start) * W) for i, j in zip(ii, jj, strict=True))
        if len(ids) > 1:
            for c in ids:
                out[c] = tuple(m for m in ids if m != c)
    return out
