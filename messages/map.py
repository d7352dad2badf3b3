"""Map messages: the occupancy grid (``agv/map``) and its incremental updates (``agv/map/updates``)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any

import msgspec
from msgspec import Meta

from .types import MAX_GRID_CELLS, Cells, Finite, Positive, Side, StampNs, Text

if TYPE_CHECKING:  # the grid model lives with the planner; imported lazily (it pulls in scipy)
    import numpy as np

    from services.core.grid import Grid

FREE = 0
OCCUPIED = 100
UNKNOWN = 255  # ROS's int8 -1 seen as an unsigned byte
OCCUPIED_THRESHOLD = 50  # a cell with value >= 50 (or unknown) is blocked
# bytes.translate deletes the valid values; anything left over is an invalid cell value
_VALID_VALUES = bytes(range(0, 101)) + bytes([UNKNOWN])

__all__ = ["OccupancyGrid", "MapUpdate", "FREE", "OCCUPIED", "UNKNOWN", "OCCUPIED_THRESHOLD"]


class OccupancyGrid(msgspec.Struct, frozen=True, kw_only=True):
    """A static map: ``data`` holds ``height`` rows of ``width`` bytes, row ``j`` grows with ``y``.

    Cell values: 0 free, 100 occupied, 1..99 occupancy in percent, 255 unknown. Cell ``(i, j)``
    has its centre at ``origin + ((i + .5) * resolution, (j + .5) * resolution)`` (the
    convention of ``services/core/grid.py``).
    """

    stamp_ns: StampNs
    resolution: Positive  # [m/cell]
    origin_x: Finite  # [m] world x of the lower-left corner of cell (0, 0)
    origin_y: Finite  # [m]
    width: Side  # [cells] columns (i, along x)
    height: Side  # [cells] rows (j, along y)
    data: Annotated[bytes, Meta(max_length=MAX_GRID_CELLS)]  # row-major uint8, width * height
    frame_id: Text = "map"
    name: Text = ""

    def __post_init__(self) -> None:
        cells = self.width * self.height
        if cells > MAX_GRID_CELLS:
            raise ValueError(
                f"grid of {self.width} x {self.height} cells exceeds the limit of {MAX_GRID_CELLS} cells"
            )
        if len(self.data) != cells:
            raise ValueError(
                f"grid data has {len(self.data)} bytes, expected width * height = "
                f"{self.width} * {self.height} = {cells}"
            )
        if self.data.translate(None, _VALID_VALUES):
            raise ValueError("grid data holds cell values other than 0..100 and 255 (unknown)")

    def same_map(self, other: OccupancyGrid | None) -> bool:
        """Does ``other`` describe the same map (cells, resolution, origin, frame), whatever its stamp?

        A latched map reaches a subscriber twice at times (history and live, or a publisher's
        restart): a consumer that rebuilt its state each time would lose what it built on it
        at an arbitrary, load-dependent moment.
        """
        return other is not None and (
            self.width, self.height, self.resolution, self.origin_x, self.origin_y, self.frame_id, self.data
        ) == (other.width, other.height, other.resolution, other.origin_x, other.origin_y, other.frame_id,
              other.data)  # fmt: skip

    def to_numpy(self) -> np.ndarray:
        """Read-only ``uint8`` view of shape ``(height, width)``, indexed ``[j, i]``."""
        import numpy as np

        return np.frombuffer(self.data, dtype=np.uint8).reshape(self.height, self.width)

    def blocked(self) -> np.ndarray:
        """Boolean ``(height, width)``: occupied (>= 50) or unknown cells."""
        return self.to_numpy() >= OCCUPIED_THRESHOLD

    def to_grid(self) -> Grid:
        """The project's ``Grid`` model of this map."""
        from services.core.grid import Grid

        return Grid(
            self.blocked(), float(self.resolution), float(self.origin_x), float(self.origin_y), name=self.name
        )

    @classmethod
    def from_grid(cls, grid: Any, *, stamp_ns: int = 0, **fields: Any) -> OccupancyGrid:
        """Encode a ``Grid`` (or anything with ``blocked``, ``resolution``, ``origin_x/y``)."""
        import numpy as np

        blocked = np.asarray(grid.blocked, dtype=bool)
        data = np.where(blocked, np.uint8(OCCUPIED), np.uint8(FREE)).astype(np.uint8).tobytes()
        fields.setdefault("name", str(getattr(grid, "name", "") or "")[:256])
        return cls(
            stamp_ns=stamp_ns,
            resolution=float(grid.resolution),
            origin_x=float(grid.origin_x),
            origin_y=float(grid.origin_y),
            width=int(blocked.shape[1]),
            height=int(blocked.shape[0]),
            data=data,
            **fields,
        )


class MapUpdate(msgspec.Struct, frozen=True, kw_only=True):
    """Cells of the map that became blocked or free, as ``[[i, j], ...]`` (raw, not inflated).

    Published by the simulator (world changes) or the DWA (obstacles it sensed). Receivers
    ignore cells outside their map.
    """

    stamp_ns: StampNs
    blocked: Cells = []
    freed: Cells = []
    source: Text = ""  # who saw it: "sim", "dwa:agv1", ...
    robot_id: Text = ""  # the robot whose sensor saw it, if any

    def blocked_array(self) -> np.ndarray:
        """``(K, 2)`` int64 ``(i, j)``."""
        import numpy as np

        return np.asarray(self.blocked, dtype=np.int64).reshape(-1, 2)

    def freed_array(self) -> np.ndarray:
        import numpy as np

        return np.asarray(self.freed, dtype=np.int64).reshape(-1, 2)
