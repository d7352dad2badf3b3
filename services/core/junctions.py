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

from services.core.lanes import lane_cells

__all__ = ["traffic_cells"]


def traffic_cells(grid, radius: float, margin: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``(lane, controlled)`` as ``lane_cells``, the controlled mask grown by the pockets of open
    space narrower than a lane (``2 * (2 radius) + margin``) along the rows or the columns."""
    lane, controlled = lane_cells(grid, radius, margin)
    free = ~np.asarray(grid.blocked, dtype=bool)
    need = (4.0 * float(radius) + float(margin)) / grid.resolution
    label, n = ndimage.label(free & ~controlled)  # 4-connected pieces of open space
    if n == 0:
        return lane, controlled
    small = np.zeros(n + 1, dtype=bool)
    for k, box in enumerate(ndimage.find_objects(label), start=1):
        rows, cols = box
        small[k] = min(rows.stop - rows.start, cols.stop - cols.start) < need
    return lane, controlled | small[label]
