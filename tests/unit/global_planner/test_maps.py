import numpy as np
import pytest

from services.core.grid import Grid
from services.global_planner.maps import (
    BUNDLED_MAPS,
    MapFormatError,
    bundled_path,
    load_map,
    load_ros_yaml,
    load_scen,
    save_ros_map,
)

MAP = "type octile\nheight 3\nwidth 4\nmap\n.@..\n..T.\nGS.W\n"


def test_movingai_map_rows_follow_file_lines_and_symbols(tmp_path):
    p = tmp_path / "m.map"
    p.write_text(MAP)
    g = load_map(p)
    assert (g.width, g.height, g.resolution) == (4, 3, 1.0)
    # file line k is row k; '.', 'G', 'S' free, '@', 'T', 'W' blocked
    expected = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], bool)
    np.testing.assert_array_equal(g.blocked, expected)
    assert g.name == "m"


def test_movingai_map_accepts_crlf_line_endings(tmp_path):
    p = tmp_path / "m.map"
    p.write_bytes(MAP.replace("\n", "\r\n").encode())
    assert load_map(p).blocked.sum() == 3


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("type octile\nheight 3\nwidth 4\n", r"no 'map' line"),
        ("type octile\nheight 3\nwidth 4\n.@..\n", r"m\.map:4: unexpected header line '\.@\.\.'"),
        ("type octile\nheight x\nwidth 4\nmap\n", r"'height' is not an integer"),
        ("type octile\nwidth 4\nmap\n....\n", r"no 'height' line"),
        ("type octile\nheight 3\nwidth 4\nmap\n....\n....\n", r"only 2 grid lines"),
        ("type octile\nheight 2\nwidth 4\nmap\n....\n...\n", r"m\.map:6: grid row 1 has 3 symbols"),
        ("type octile\nheight 1\nwidth 2\nmap\n..\n..\n", r"m\.map:6: 1 non-empty lines after"),
        ("type octile\nfoo 1\nmap\n", r"m\.map:2: unexpected header line"),
    ],
)
def test_bad_movingai_maps_name_the_file_and_line(tmp_path, text, match):
    p = tmp_path / "m.map"
    p.write_text(text)
    with pytest.raises(MapFormatError, match=match):
        load_map(p)


def test_scen_with_and_without_version_header(tmp_path):
    rows = "3\tm.map\t4\t3\t0\t0\t3\t2\t3.82842712\n0\tm.map\t4\t3\t2\t0\t2\t1\t1\n"
    for text in (rows, "version 1\n" + rows):
        p = tmp_path / "m.map.scen"
        p.write_text(text)
        sc = load_scen(p)
        assert len(sc) == 2
        assert sc[0].bucket == 3 and sc[0].start == (0, 0) and sc[0].goal == (3, 2)
        assert sc[0].optimal == pytest.approx(3.82842712)
        assert sc[0].start_xy == (0.5, 0.5) and sc[1].goal_xy == (2.5, 1.5)


@pytest.mark.parametrize(
    ("row", "match"),
    [
        ("1\tm.map\t4\t3\t0\t0\t3\n", r"s\.scen:2: expected 9 tab-separated columns, got 7"),
        ("1\tm.map\t4\t3\t0\tq\t3\t2\t1.0\n", r"s\.scen:2: bad number"),
        ("1\tm.map\t4\t3\t0\t0\t4\t2\t1.0\n", r"s\.scen:2: start or goal outside the 4 x 3 map"),
        ("1\tm.map\t4\t3\t0\t0\t3\t2\tnan\n", r"s\.scen:2: optimal length"),
    ],
)
def test_bad_scen_rows_name_the_line(tmp_path, row, match):
    p = tmp_path / "s.scen"
    p.write_text("version 1\n" + row)
    with pytest.raises(MapFormatError, match=match):
        load_scen(p)


def test_bundled_maps_resolve_and_load():
    g = load_map("paper25")
    assert (g.width, g.height) == (25, 25)
    assert not g.blocked[1, 1] and not g.blocked[23, 23]
    w = load_map("warehouse")
    assert (w.width, w.height) == (161, 63)
    sc = load_scen("warehouse")
    assert sc and all(s.map_name.startswith("warehouse") for s in sc)
    assert all(not w.blocked[s.start[1], s.start[0]] and not w.blocked[s.goal[1], s.goal[0]] for s in sc)
    assert set(BUNDLED_MAPS) == {"paper25", "warehouse"}
    with pytest.raises(KeyError, match="no bundled map"):
        bundled_path("nope")


def test_a_bundled_map_loads_by_its_file_name_too():
    w = load_map("warehouse-10-20-10-2-1")
    assert w.name == "warehouse"
    assert np.array_equal(w.blocked, load_map("warehouse").blocked)


def test_resolution_option(tmp_path):
    g = load_map("paper25", resolution=0.5)
    assert g.resolution == 0.5 and g.size_m == (12.5, 12.5)
    with pytest.raises(MapFormatError, match="resolution must be a positive number"):
        load_map("paper25", resolution=0.0)
    with pytest.raises(MapFormatError, match="resolution 0.1 given, but the YAML says 0.05"):
        load_map(
            save_ros_map(Grid(np.zeros((2, 2), bool), resolution=0.05), tmp_path / "a.yaml"), resolution=0.1
        )


def test_unknown_suffix_and_image_without_resolution(tmp_path):
    with pytest.raises(MapFormatError, match=r"unknown map format '\.txt'"):
        load_map(tmp_path / "a.txt")
    with pytest.raises(MapFormatError, match="needs a resolution"):
        load_map(tmp_path / "a.png")


def test_ros_yaml_round_trip_keeps_cells_origin_and_resolution(tmp_path):
    rng = np.random.default_rng(3)
    blocked = rng.random((7, 11)) < 0.3
    g = Grid(blocked, resolution=0.05, origin_x=-12.35, origin_y=4.2)
    path = save_ros_map(g, tmp_path / "floor.yaml")
    back = load_map(path)
    np.testing.assert_array_equal(back.blocked, blocked)
    assert (back.resolution, back.origin_x, back.origin_y) == (0.05, -12.35, 4.2)
    assert back.cell_center(3, 5) == g.cell_center(3, 5)


def _write_pgm(path, pixels):
    from PIL import Image

    Image.fromarray(np.asarray(pixels, dtype=np.uint8)).save(path)


def test_ros_yaml_flips_rows_thresholds_and_negate(tmp_path):
    # image top row = highest y. 0 = black (occupied), 254 = free, 205 = unknown -> blocked
    _write_pgm(tmp_path / "m.pgm", [[0, 254, 205], [254, 254, 254]])
    (tmp_path / "m.yaml").write_text(
        "image: m.pgm  # comment\nresolution: 0.5\norigin: [1.0, -2.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    g = load_ros_yaml(tmp_path / "m.yaml")
    np.testing.assert_array_equal(g.blocked, [[False, False, False], [True, False, True]])
    assert g.is_blocked_at(1.1, -1.1)  # top-left pixel: x in [1, 1.5), y in [-1.5, -1)
    (tmp_path / "n.yaml").write_text(
        "image: m.pgm\nresolution: 0.5\norigin:\n  - 0\n  - 0\n  - 0\nnegate: 1\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    n = load_ros_yaml(tmp_path / "n.yaml")  # negated: black is free, 254 occupied
    np.testing.assert_array_equal(n.blocked, [[True, True, True], [False, True, True]])


@pytest.mark.parametrize(
    ("yaml", "match"),
    [
        ("resolution: 0.5\norigin: [0, 0, 0]\n", r"missing field 'image'"),
        ("image: m.pgm\norigin: [0, 0, 0]\n", r"missing field 'resolution'"),
        (
            "image: m.pgm\nresolution: fast\norigin: [0, 0, 0]\n",
            r"m\.yaml:2: field 'resolution' must be a number",
        ),
        ("image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\n", r"m\.yaml:2: field 'resolution' must be > 0"),
        ("image: m.pgm\nresolution: 1\norigin: [0, 0]\n", r"m\.yaml:3: field 'origin' must be \[x, y, yaw\]"),
        (
            "image: m.pgm\nresolution: 1\norigin: [0, 0, 0.5]\n",
            r"m\.yaml:3: origin yaw 0\.5 rad is not supported",
        ),
        ("image: m.pgm\nresolution: 1\norigin: [0, 0, 0]\nnegate: 2\n", r"m\.yaml:4: field 'negate'"),
        ("image: m.pgm\nresolution: 1\norigin: [0, 0, 0]\nfree_thresh: 0.9\n", r"free_thresh <= occupied"),
        ("image: m.pgm\nresolution: 1\norigin: [0, 0, 0]\nmode: scale\n", r"only 'mode: trinary'"),
        (
            "image: gone.pgm\nresolution: 1\norigin: [0, 0, 0]\n",
            r"m\.yaml:1: image file .*gone\.pgm does not exist",
        ),
        ("image: m.pgm\nresolution 1\n", r"m\.yaml:2: expected 'key: value'"),
    ],
)
def test_bad_ros_yaml_names_the_field_and_line(tmp_path, yaml, match):
    _write_pgm(tmp_path / "m.pgm", [[0, 254]])
    (tmp_path / "m.yaml").write_text(yaml)
    with pytest.raises(MapFormatError, match=match):
        load_map(tmp_path / "m.yaml")


def test_corrupt_image_is_a_format_error(tmp_path):
    (tmp_path / "bad.png").write_bytes(b"not a png at all")
    with pytest.raises(MapFormatError, match=r"bad\.png"):
        load_map(tmp_path / "bad.png", resolution=0.1)


def test_plain_image_with_resolution(tmp_path):
    _write_pgm(tmp_path / "a.png", [[255, 0], [255, 255]])
    g = load_map(tmp_path / "a.png", resolution=0.25)
    assert g.resolution == 0.25 and (g.origin_x, g.origin_y) == (0.0, 0.0)
    np.testing.assert_array_equal(g.blocked, [[False, False], [False, True]])
