"""Map loaders: Moving AI ``.map``/``.scen``, ROS ``map_server`` YAML + image, plain images.

Every loader returns the project's one ``Grid`` (see ``grid.py``: row ``j`` grows with ``y``).

* Moving AI ``.map`` (Sturtevant 2012): header ``type``/``height``/``width``/``map``, then
  ``height`` lines of ``width`` symbols; 1 m per cell; file line ``k`` of the grid is row
  ``k``; ``.``, ``G`` and ``S`` are free, every other symbol is blocked.
* Moving AI ``.scen``: optional ``version 1`` header, then 9 tab-separated columns: bucket,
  map, width, height, start x, start y, goal x, goal y, optimal octile length; ``x`` is the
  column ``i`` and ``y`` the row ``j``.
* ROS ``map_server`` YAML (``image``, ``resolution``, ``origin: [x, y, yaw]``, ``negate``,
  ``occupied_thresh``, ``free_thresh``, optional ``mode: trinary``): occupancy of a pixel is
  ``(255 - p) / 255`` (``p / 255`` with ``negate: 1``); above ``occupied_thresh`` is occupied,
  below ``free_thresh`` free, in between *unknown*, which we treat as blocked (an AGV must not
  plan through space nobody has seen). The image's top row is the highest ``y``, so rows are
  flipped. A non-zero ``yaw`` is rejected: the grid model is axis-aligned.
* A plain PNG/PGM image with an explicit resolution: same thresholds as the ROS defaults
  (dark is blocked), origin (0, 0), top row = highest ``y``.

Malformed input raises ``MapFormatError`` naming the file and the line or field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from services.core.grid import Grid

__all__ = [
    "MapFormatError",
    "Scenario",
    "BUNDLED_MAPS",
    "bundled_path",
    "load_map",
    "load_movingai_map",
    "load_scen",
    "load_ros_yaml",
    "load_image",
    "save_ros_map",
]

FREE_SYMBOLS = frozenset(".GS")
IMAGE_SUFFIXES = frozenset({".png", ".pgm", ".ppm", ".bmp", ".tif", ".tiff"})
ROS_DEFAULT_OCCUPIED = 0.65  # map_server's usual defaults
ROS_DEFAULT_FREE = 0.196

# bundled name -> (map file, scen file or None), inside services/global_planner/maps/
BUNDLED_MAPS: dict[str, tuple[str, str | None]] = {
    "paper25": ("paper25.map", None),
    "warehouse": ("warehouse-10-20-10-2-1.map", "warehouse-10-20-10-2-1-even-1.scen"),
}


class MapFormatError(ValueError):
    """A map or scenario file that cannot be read; the message names the file and line/field."""


@dataclass(frozen=True, slots=True)
class Scenario:
    """One Moving AI query: start and goal cells ``(i, j)`` and the optimal octile length."""

    bucket: int
    map_name: str
    width: int
    height: int
    start: tuple[int, int]  # (i, j) = (x, y) of the .scen
    goal: tuple[int, int]
    optimal: float  # [cells] octile, no corner cutting

    @property
    def start_xy(self) -> tuple[float, float]:
        """Start cell centre in cell units (= metres at 1 m/cell, origin 0)."""
        return (self.start[0] + 0.5, self.start[1] + 0.5)

    @property
    def goal_xy(self) -> tuple[float, float]:
        return (self.goal[0] + 0.5, self.goal[1] + 0.5)


def bundled_path(name: str, kind: str = "map") -> Path:
    """Path of a bundled map (``kind="map"``) or its scenario file (``kind="scen"``)."""
    if name not in BUNDLED_MAPS:
        raise KeyError(f"no bundled map named {name!r}; bundled: {', '.join(sorted(BUNDLED_MAPS))}")
    map_file, scen_file = BUNDLED_MAPS[name]
    fname = map_file if kind == "map" else scen_file
    if fname is None:
        raise KeyError(f"bundled map {name!r} has no scenario file")
    return Path(str(resources.files("services.global_planner").joinpath("maps", fname)))


def load_map(source: str | Path, resolution: float | None = None) -> Grid:
    """Load a grid from a bundled name, a ``.map``, a ROS ``.yaml``/``.yml`` or an image.

    ``resolution`` [m/cell] is required for plain images, optional for ``.map`` (default 1 m)
    and not allowed to contradict a ROS YAML (which carries its own).
    """
    if resolution is not None and not (math.isfinite(resolution) and resolution > 0):
        raise MapFormatError(
            f"{source}: resolution must be a positive number of metres per cell, got {resolution}"
        )
    res = 1.0 if resolution is None else resolution
    if isinstance(source, str) and source in BUNDLED_MAPS:
        return load_movingai_map(bundled_path(source), resolution=res, name=source)
    if isinstance(source, str):  # a bundled map by its file's name ("warehouse-10-20-10-2-1")
        for name, (fname, _) in BUNDLED_MAPS.items():
            if source == Path(fname).stem:
                return load_movingai_map(bundled_path(name), resolution=res, name=name)
    path = Path(source)
    suffix = path.suffix.lower()
    if suffix == ".map":
        return load_movingai_map(path, resolution=res)
    if suffix in (".yaml", ".yml"):
        grid = load_ros_yaml(path)
        if resolution is not None and not math.isclose(resolution, grid.resolution):
            raise MapFormatError(
                f"{path}: resolution {resolution} given, but the YAML says {grid.resolution}"
            )
        return grid
    if suffix in IMAGE_SUFFIXES:
        if resolution is None:
            raise MapFormatError(f"{path}: a plain image needs a resolution [m/cell] (--resolution)")
        return load_image(path, resolution)
    known = ", ".join(sorted(BUNDLED_MAPS))
    raise MapFormatError(
        f"{path}: unknown map format {suffix or '(no suffix)'!r}; expected .map, .yaml/.yml, "
        f".png/.pgm or a bundled name ({known})"
    )


# -- Moving AI ----------------------------------------------------------------------------------
def _read_text(path: Path) -> list[str]:
    try:
        text = path.read_text(encoding="ascii")
    except UnicodeDecodeError as exc:
        raise MapFormatError(f"{path}: not an ASCII text file ({exc.reason} at byte {exc.start})") from exc
    return text.splitlines()


def load_movingai_map(path: str | Path, resolution: float = 1.0, name: str | None = None) -> Grid:
    """Read a Moving AI ``.map`` file (file line ``k`` of the grid is row ``k``)."""
    path = Path(path)
    lines = _read_text(path)
    header: dict[str, str] = {}
    k = 0
    while k < len(lines):
        line = lines[k].strip()
        k += 1
        if not line:
            continue
        if line == "map":
            break
        key, _, value = line.partition(" ")
        if key not in ("type", "height", "width"):
            raise MapFormatError(f"{path}:{k}: unexpected header line {line!r} (want type/height/width/map)")
        header[key] = value.strip()
    else:
        raise MapFormatError(f"{path}: no 'map' line ending the header")
    dims = {}
    for key in ("height", "width"):
        if key not in header:
            raise MapFormatError(f"{path}: header has no {key!r} line")
        try:
            dims[key] = int(header[key])
        except ValueError:
            raise MapFormatError(f"{path}: header field {key!r} is not an integer: {header[key]!r}") from None
        if dims[key] < 1:
            raise MapFormatError(f"{path}: header field {key!r} must be >= 1, got {dims[key]}")
    h, w = dims["height"], dims["width"]
    rows = lines[k : k + h]
    if len(rows) < h:
        raise MapFormatError(f"{path}: header says height {h}, but only {len(rows)} grid lines follow")
    extra = [ln for ln in lines[k + h :] if ln.strip()]
    if extra:
        raise MapFormatError(f"{path}:{k + h + 1}: {len(extra)} non-empty lines after the {h} grid rows")
    blocked = np.ones((h, w), dtype=bool)
    for j, row in enumerate(rows):
        row = row.rstrip("\r\n")
        if len(row) != w:
            raise MapFormatError(
                f"{path}:{k + j + 1}: grid row {j} has {len(row)} symbols, header width is {w}"
            )
        codes = np.frombuffer(row.encode("ascii"), dtype=np.uint8)
        blocked[j] = ~np.isin(codes, np.frombuffer(b".GS", dtype=np.uint8))
    return Grid(blocked, resolution=resolution, name=name or path.stem)


def load_scen(path: str | Path) -> list[Scenario]:
    """Read a Moving AI ``.scen`` file; the ``version`` header line is optional."""
    if isinstance(path, str) and path in BUNDLED_MAPS:
        path = bundled_path(path, "scen")
    path = Path(path)
    out: list[Scenario] = []
    for k, line in enumerate(_read_text(path), start=1):
        if not line.strip():
            continue
        if k == 1 and line.strip().lower().startswith("version"):
            continue
        cols = line.rstrip("\r\n").split("\t")
        if len(cols) != 9:
            cols = line.split()  # some copies use spaces; map names then must have none
        if len(cols) != 9:
            raise MapFormatError(f"{path}:{k}: expected 9 tab-separated columns, got {len(cols)}")
        try:
            bucket, w, h, sx, sy, gx, gy = (int(cols[c]) for c in (0, 2, 3, 4, 5, 6, 7))
            optimal = float(cols[8])
        except ValueError as exc:
            raise MapFormatError(f"{path}:{k}: bad number ({exc})") from None
        if not (0 <= sx < w and 0 <= gx < w and 0 <= sy < h and 0 <= gy < h):
            raise MapFormatError(f"{path}:{k}: start or goal outside the {w} x {h} map")
        if not math.isfinite(optimal) or optimal < 0:
            raise MapFormatError(f"{path}:{k}: optimal length must be finite and >= 0, got {cols[8]!r}")
        out.append(Scenario(bucket, cols[1], w, h, (sx, sy), (gx, gy), optimal))
    return out


# -- ROS map_server -----------------------------------------------------------------------------
def _parse_scalar(text: str) -> str | float | list:
    text = text.strip()
    if text.startswith("[") and text.endswith("]"):
        return [_parse_scalar(t) for t in text[1:-1].split(",") if t.strip()]
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    try:
        return float(text)
    except ValueError:
        return text


def _parse_simple_yaml(path: Path) -> dict[str, tuple[int, object]]:
    """The flat ``key: value`` YAML that map_server writes (flow or block lists allowed).

    Returns ``{key: (line number, value)}``. A full YAML library is not a dependency.
    """
    out: dict[str, tuple[int, object]] = {}
    last_key: str | None = None
    for k, raw in enumerate(_read_text(path), start=1):
        stripped = raw.split(" #", 1)[0].strip()
        if not stripped or stripped.startswith("#") or stripped == "---":
            continue
        if stripped.startswith("- ") and last_key is not None:
            lk, val = out[last_key]
            if val == "":
                val = []
            if not isinstance(val, list):
                raise MapFormatError(f"{path}:{k}: list item under non-list field {last_key!r}")
            val.append(_parse_scalar(stripped[2:]))
            out[last_key] = (lk, val)
            continue
        key, sep, value = stripped.partition(":")
        if not sep or not key.strip():
            raise MapFormatError(f"{path}:{k}: expected 'key: value', got {stripped!r}")
        last_key = key.strip()
        out[last_key] = (k, _parse_scalar(value) if value.strip() else "")
    return out


def _field(path: Path, doc: dict, key: str, kind: type, default=None):
    if key not in doc:
        if default is None:
            raise MapFormatError(f"{path}: missing field {key!r}")
        return default
    line, value = doc[key]
    if kind is float:
        if isinstance(value, float) and math.isfinite(value):
            return value
        raise MapFormatError(f"{path}:{line}: field {key!r} must be a number, got {value!r}")
    if kind is str:
        if isinstance(value, str) and value:
            return value
        raise MapFormatError(f"{path}:{line}: field {key!r} must be a non-empty string, got {value!r}")
    if kind is list:
        if isinstance(value, list) and len(value) == 3 and all(isinstance(v, float) for v in value):
            return value
        raise MapFormatError(f"{path}:{line}: field {key!r} must be [x, y, yaw] numbers, got {value!r}")
    raise TypeError(kind)


def _occupancy(path: Path, image_path: Path, negate: bool) -> np.ndarray:
    """Pixel occupancy in [0, 1] (map_server: 1 - p/255 unless negated), rows as in the image."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(image_path) as img:
            img.load()
            mode = img.mode
            arr = np.asarray(img.convert("RGBA") if mode == "P" else img)
    except (UnidentifiedImageError, OSError) as exc:
        raise MapFormatError(f"{path}: cannot read image {image_path}: {exc}") from exc
    arr = arr.astype(np.float64)
    if arr.ndim == 3:  # colour: map_server averages the colour channels, ignoring alpha
        arr = arr[..., :3].mean(axis=2) if arr.shape[2] >= 3 else arr[..., 0]
    if mode == "1":
        arr = arr * 255.0
    elif mode.startswith("I"):  # 16/32-bit greyscale
        arr = arr * (255.0 / 65535.0)
    p = arr / 255.0
    return p if negate else 1.0 - p


def _threshold(occ: np.ndarray, free: float) -> np.ndarray:
    """Blocked = occupied (``> occupied_thresh``) or unknown: everything not below ``free``."""
    return ~(occ < free)


def load_ros_yaml(path: str | Path) -> Grid:
    """Read a ROS ``map_server`` map: the YAML and the image it names (relative to the YAML)."""
    path = Path(path)
    doc = _parse_simple_yaml(path)
    image = _field(path, doc, "image", str)
    resolution = _field(path, doc, "resolution", float)
    if resolution <= 0:
        raise MapFormatError(
            f"{path}:{doc['resolution'][0]}: field 'resolution' must be > 0, got {resolution}"
        )
    origin = _field(path, doc, "origin", list)
    if origin[2] != 0.0:
        raise MapFormatError(
            f"{path}:{doc['origin'][0]}: origin yaw {origin[2]} rad is not supported (the grid is "
            "axis-aligned); rotate the image and set yaw to 0"
        )
    negate = _field(path, doc, "negate", float, 0.0)
    if negate not in (0.0, 1.0):
        raise MapFormatError(f"{path}:{doc['negate'][0]}: field 'negate' must be 0 or 1, got {negate}")
    occ_t = _field(path, doc, "occupied_thresh", float, ROS_DEFAULT_OCCUPIED)
    free_t = _field(path, doc, "free_thresh", float, ROS_DEFAULT_FREE)
    if not (0.0 <= free_t <= occ_t <= 1.0):
        raise MapFormatError(
            f"{path}: need 0 <= free_thresh <= occupied_thresh <= 1, got {free_t} and {occ_t}"
        )
    if "mode" in doc and doc["mode"][1] != "trinary":
        raise MapFormatError(
            f"{path}:{doc['mode'][0]}: only 'mode: trinary' is supported, got {doc['mode'][1]!r}"
        )
    image_path = Path(image) if Path(image).is_absolute() else path.parent / image
    if not image_path.exists():
        raise MapFormatError(f"{path}:{doc['image'][0]}: image file {image_path} does not exist")
    occ = _occupancy(path, image_path, bool(negate))
    blocked = np.flipud(_threshold(occ, free_t))
    return Grid(blocked, resolution=resolution, origin_x=origin[0], origin_y=origin[1], name=path.stem)


def load_image(path: str | Path, resolution: float) -> Grid:
    """A plain occupancy image (dark = blocked, ROS default thresholds), origin (0, 0)."""
    path = Path(path)
    if not (math.isfinite(resolution) and resolution > 0):
        raise MapFormatError(f"{path}: resolution must be a positive number of metres, got {resolution}")
    if not path.exists():
        raise FileNotFoundError(f"map image {path} does not exist")
    occ = _occupancy(path, path, negate=False)
    blocked = np.flipud(_threshold(occ, ROS_DEFAULT_FREE))
    return Grid(blocked, resolution=resolution, name=path.stem)


def save_ros_map(grid: Grid, yaml_path: str | Path, image_suffix: str = ".pgm") -> Path:
    """Write ``grid`` as a ROS ``map_server`` YAML + image (blocked black, free white)."""
    yaml_path = Path(yaml_path)
    from PIL import Image

    image_path = yaml_path.with_suffix(image_suffix)
    pixels = np.where(np.flipud(grid.blocked), 0, 254).astype(np.uint8)
    Image.fromarray(pixels).save(image_path)
    yaml_path.write_text(
        f"image: {image_path.name}\n"
        f"resolution: {grid.resolution!r}\n"
        f"origin: [{grid.origin_x!r}, {grid.origin_y!r}, 0.0]\n"
        "negate: 0\n"
        f"occupied_thresh: {ROS_DEFAULT_OCCUPIED}\n"
        f"free_thresh: {ROS_DEFAULT_FREE}\n",
        encoding="ascii",
    )
    return yaml_path
