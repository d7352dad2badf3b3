"""The project's one occupancy-grid model, and obstacle inflation (paper 1.1).

Conventions (used by every module, planner, DWA and simulator alike):

* ``blocked`` is a boolean array of shape ``(height, width)``, row-major; row ``j``
  grows with ``y`` and column ``i`` grows with ``x``.
* Cell ``(i, j)`` spans ``[i, i + 1) x [j, j + 1)`` in cell units and has its centre at
  ``origin + ((i + 0.5) * resolution, (j + 0.5) * resolution)`` in metres.
* Indexing is always ``blocked[j, i]`` (row, column); public APIs take and return
  ``(i, j)`` = ``(col, row)`` pairs and ``(x, y)`` metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

__all__ = ["Grid", "inflate", "inflation_kernel"]


@dataclass(frozen=True, eq=False)
class Grid:
    """An occupancy grid: which cells are blocked, and where they are in the world."""

    blocked: np.ndarray  # bool (height, width), blocked[j, i]
    resolution: float = 1.0  # [m/cell]
    origin_x: float = 0.0  # [m] world x of the lower-left corner of cell (0, 0)
    origin_y: float = 0.0  # [m]
    name: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        b = np.asarray(self.blocked)
        if b.ndim != 2 or b.shape[0] < 1 or b.shape[1] < 1:
            raise ValueError(f"grid must be a non-empty 2-D array, got shape {b.shape}")
        if not np.isfinite(self.resolution) or self.resolution <= 0:
            raise ValueError(f"grid resolution must be a positive number of metres, got {self.resolution}")
        if not (np.isfinite(self.origin_x) and np.isfinite(self.origin_y)):
            raise ValueError("grid origin must be finite")
        if b.dtype != np.bool_ or not b.flags.c_contiguous:
            b = np.ascontiguousarray(b, dtype=bool)
        object.__setattr__(self, "blocked", b)

    # -- shape ---------------------------------------------------------------------------------
    @property
    def width(self) -> int:
        return int(self.blocked.shape[1])

    @property
    def height(self) -> int:
        return int(self.blocked.shape[0])

    @property
    def size_m(self) -> tuple[float, float]:
        """Extent of the map in metres (x, y)."""
        return self.width * self.resolution, self.height * self.resolution

    # -- coordinates ---------------------------------------------------------------------------
    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """Cell ``(i, j)`` containing the point; may lie outside the grid (check ``in_bounds``)."""
        return (
            int(np.floor((x - self.origin_x) / self.resolution)),
            int(np.floor((y - self.origin_y) / self.resolution)),
        )

    def world_to_cells(self, xy: np.ndarray) -> np.ndarray:
        """Vectorised ``world_to_cell``: ``(N, 2)`` metres -> ``(N, 2)`` int64 ``(i, j)``."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        org = np.array([self.origin_x, self.origin_y])
        return np.floor((xy - org) / self.resolution).astype(np.int64)

    def cell_center(self, i: int | np.ndarray, j: int | np.ndarray) -> tuple:
        """World coordinates of the centre of cell ``(i, j)`` (scalars or arrays)."""
        return (
            self.origin_x + (np.asarray(i) + 0.5) * self.resolution,
            self.origin_y + (np.asarray(j) + 0.5) * self.resolution,
        )

    def cells_to_world(self, ij: np.ndarray) -> np.ndarray:
        """``(N, 2)`` cells -> ``(N, 2)`` metres of their centres."""
        ij = np.asarray(ij, dtype=float).reshape(-1, 2)
        return np.array([self.origin_x, self.origin_y]) + (ij + 0.5) * self.resolution

    def in_bounds(self, i: int, j: int) -> bool:
        return 0 <= i < self.width and 0 <= j < self.height

    def cells_inside(self, ij: np.ndarray) -> np.ndarray:
        """The ``(N, 2)`` cells ``(i, j)`` of ``ij`` that lie on the map (others dropped)."""
        ij = np.asarray(ij).reshape(-1, 2)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < self.width) & (ij[:, 1] >= 0) & (ij[:, 1] < self.height)
        return ij[ok]

    def contains(self, x: float, y: float) -> bool:
        """True when the point lies on the map."""
        i, j = self.world_to_cell(x, y)
        return self.in_bounds(i, j)

    def is_blocked_at(self, x: float, y: float) -> bool:
        """True when the point is off the map or in a blocked cell."""
        i, j = self.world_to_cell(x, y)
        return not self.in_bounds(i, j) or bool(self.blocked[j, i])

    # -- derived grids -------------------------------------------------------------------------
    def with_blocked(self, blocked: np.ndarray) -> Grid:
        """Same geometry, other cells."""
        return Grid(blocked, self.resolution, self.origin_x, self.origin_y, self.name)

    def inflated(self, radius: float) -> Grid:
        """This grid with every obstacle grown by ``radius`` metres (see ``inflate``)."""
        return self.with_blocked(inflate(self.blocked, radius, self.resolution))


def inflation_kernel(radius: float, resolution: float = 1.0) -> np.ndarray:
    """Offsets whose cell square lies closer than ``radius`` to a cell centre.

    A free cell becomes blocked when its centre lies closer than the radius to any blocked
    cell, i.e. to the nearest point of that cell's square. For a blocked cell at offset
    ``(a, b)`` cells the distance from the centre to its square is
    ``res * hypot(max(|a| - 0.5, 0), max(|b| - 0.5, 0))``: exact Euclidean, not a square kernel.
    Returns a boolean ``(2r+1, 2r+1)`` structuring element.
    """
    if not np.isfinite(radius) or radius < 0:
        raise ValueError(f"inflation radius must be >= 0 m, got {radius}")
    r_cells = radius / resolution
    n = int(np.ceil(r_cells + 0.5))
    off = np.arange(-n, n + 1, dtype=float)
    a, b = np.meshgrid(off, off, indexing="xy")
    d = np.hypot(np.maximum(np.abs(a) - 0.5, 0.0), np.maximum(np.abs(b) - 0.5, 0.0))
    return d < r_cells


def inflate(blocked: np.ndarray, radius: float, resolution: float = 1.0) -> np.ndarray:
    """Grow obstacles by ``radius`` metres: the configuration space of a disc robot (paper 1.1).

    A radius of 0 returns a copy. Cells outside the map are not treated as obstacles; the
    planners never leave the map anyway.
    """
    blocked = np.asarray(blocked, dtype=bool)
    kernel = inflation_kernel(radius, resolution)
    if kernel.sum() <= 1:
        return blocked.copy()
    return ndimage.binary_dilation(blocked, structure=kernel)
