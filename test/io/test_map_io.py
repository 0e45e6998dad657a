"""Tests of the map loaders (biastar_ms_ros.io: images, map_server, movingai).

Expected values for the real maps are computed here independently of the
loader (PGM bytes read with numpy and thresholded by the nav2 formula, Moving AI
characters counted), or taken from the README of ../shared/maps and from
nav2_map_server's own test constants for testmap.
"""
from __future__ import annotations

import math
import re
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml

from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.io import (
    MAX_MAP_CELLS,
    MapLoadError,
    Scenario,
    load_map,
    load_map_server_yaml,
    load_movingai_map,
    load_movingai_scen,
    read_image,
    read_png,
    read_pnm,
    save_map_server_yaml,
)

# ----------------------------------------------------------------- helpers


def _pgm_bytes_independent(path: Path) -> np.ndarray:
    """Pixels (H, W) uint8 of a binary 8-bit PGM whose header items end lines."""
    raw = path.read_bytes()
    tokens: list[bytes] = []
    offset = 0
    while len(tokens) < 4:
        end = raw.index(b"\n", offset)
        line = raw[offset:end]
        offset = end + 1
        if not line.startswith(b"#"):
            tokens.extend(line.split())
    assert tokens[0] == b"P5" and tokens[3] == b"255"
    w, h = int(tokens[1]), int(tokens[2])
    return np.frombuffer(raw[offset:offset + w * h], dtype=np.uint8).reshape(h, w)


def _trinary(pixels: np.ndarray, occ_th: float, free_th: float) -> np.ndarray:
    occ = 1.0 - pixels.astype(float) / 255.0
    return np.where(occ > occ_th, 100, np.where(occ < free_th, 0, -1)).astype(np.int8)


def _write_pgm(path: Path, pixels: np.ndarray, maxval: int = 255, plain: bool = False) -> None:
    h, w = pixels.shape
    if plain:
        body = "\n".join(" ".join(str(int(v)) for v in row) for row in pixels)
        path.write_text(f"P2\n# plain\n{w} {h}\n{maxval}\n{body}\n")
    else:
        dtype = np.uint8 if maxval < 256 else np.dtype(">u2")
        path.write_bytes(f"P5\n{w} {h}\n{maxval}\n".encode() + pixels.astype(dtype).tobytes())


def _write_yaml(path: Path, image: str, /, **overrides) -> Path:
    doc = {"image": image, "resolution": 0.05, "origin": [0.0, 0.0, 0.0], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196}
    doc.update(overrides)
    doc = {k: v for k, v in doc.items() if v is not _DROP}
    path.write_text(yaml.safe_dump(doc))
    return path


_DROP = object()


def _paeth(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    a, b, c = (x.astype(np.int32) for x in (a, b, c))
    p = a + b - c
    pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
    return np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))


def _encode_png(samples: np.ndarray, color_type: int, depth: int = 8,
                palette: np.ndarray | None = None, trns: bytes | None = None,
                interlace: int = 0) -> bytes:
    """Minimal PNG encoder; row r uses filter r % 5 (exercises all five filters)."""
    h, w = samples.shape[:2]
    samples = samples.reshape(h, w, -1)
    channels = samples.shape[2]
    if depth == 16:
        rows = samples.astype(">u2").reshape(h, -1).view(np.uint8).reshape(h, -1)
    elif depth == 8:
        rows = samples.astype(np.uint8).reshape(h, -1)
    else:
        shifts = np.arange(depth - 1, -1, -1)
        bits = ((samples[..., 0, None].astype(np.uint16) >> shifts) & 1).astype(np.uint8)
        rows = np.packbits(bits.reshape(h, w * depth), axis=1)
    bpp = max(1, channels * depth // 8)
    out = bytearray()
    prior = np.zeros(rows.shape[1], dtype=np.uint8)
    for r in range(h):
        cur = rows[r]
        left = np.concatenate([np.zeros(bpp, np.uint8), cur[:-bpp]])[:len(cur)]
        upleft = np.concatenate([np.zeros(bpp, np.uint8), prior[:-bpp]])[:len(cur)]
        kind = r % 5
        pred = [np.zeros_like(cur, dtype=np.int32), left.astype(np.int32),
                prior.astype(np.int32),
                (left.astype(np.int32) + prior.astype(np.int32)) // 2,
                _paeth(left, prior, upleft)][kind]
        out.append(kind)
        out += ((cur.astype(np.int32) - pred) % 256).astype(np.uint8).tobytes()
        prior = cur

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(
            ">I", zlib.crc32(kind + body))

    png = b"\x89PNG\r\n\x1a\n" + chunk(
        b"IHDR", struct.pack(">IIBBBBB", w, h, depth, color_type, 0, 0, interlace))
    if palette is not None:
        png += chunk(b"PLTE", palette.astype(np.uint8).tobytes())
    if trns is not None:
        png += chunk(b"tRNS", trns)
    data = zlib.compress(bytes(out))
    png += chunk(b"IDAT", data[:len(data) // 2]) + chunk(b"IDAT", data[len(data) // 2:])
    return png + chunk(b"IEND", b"")


def _expect_error(fragment: str, file_name: str, fn, *args) -> MapLoadError:
    with pytest.raises(MapLoadError) as info:
        fn(*args)
    message = str(info.value)
    assert file_name in message, message
    assert re.search(fragment, message, re.IGNORECASE), message
    return info.value


# -------------------------------------------------------- real ROS maps

ROS_MAPS = [
    # name, width, height, resolution, origin, image
    ("tb3_sandbox", 384, 384, 0.05, (-10.0, -10.0, 0.0), "tb3_sandbox.pgm"),
    ("depot", 604, 307, 0.05, (0.0, 0.0, 0.0), "depot.pgm"),
    ("testmap", 10, 10, 0.1, (2.0, 3.0, 1.0), "testmap.pgm"),
]


@pytest.mark.parametrize("name,width,height,res,origin,pgm", ROS_MAPS)
def test_ros_maps_metadata_and_cells(shared_maps, name, width, height, res, origin, pgm):
    grid = load_map(shared_maps / "ros" / f"{name}.yaml")
    assert isinstance(grid, GridMap)
    assert (grid.width, grid.height) == (width, height)
    assert grid.data.shape == (height, width) and grid.data.dtype == np.int8
    assert grid.resolution == pytest.approx(res)
    assert (grid.origin_x, grid.origin_y, grid.origin_yaw) == pytest.approx(origin)
    assert grid.frame_id == "map"

    meta = yaml.safe_load((shared_maps / "ros" / f"{name}.yaml").read_text())
    pixels = _pgm_bytes_independent(shared_maps / "ros" / pgm)
    expected_image_rows = _trinary(pixels, meta["occupied_thresh"], meta["free_thresh"])
    # Counts of free / occupied / unknown, then every cell (image flipped).
    for value in (0, 100, -1):
        assert int((grid.data == value).sum()) == int((expected_image_rows == value).sum())
    assert set(np.unique(grid.data)) <= {-1, 0, 100}
    np.testing.assert_array_equal(grid.data, expected_image_rows[::-1])


def test_real_maps_have_all_three_classes_where_expected(shared_maps):
    tb3 = load_map_server_yaml(shared_maps / "ros" / "tb3_sandbox.yaml")
    counts = {v: int((tb3.data == v).sum()) for v in (0, 100, -1)}
    assert all(c > 0 for c in counts.values()), counts
    assert sum(counts.values()) == 384 * 384


def test_image_top_row_is_last_grid_row(shared_maps):
    pixels = _pgm_bytes_independent(shared_maps / "ros" / "depot.pgm")
    grid = load_map_server_yaml(shared_maps / "ros" / "depot.yaml")
    np.testing.assert_array_equal(grid.data[-1], _trinary(pixels[0], 0.65, 0.25))
    np.testing.assert_array_equal(grid.data[0], _trinary(pixels[-1], 0.65, 0.25))
    assert not np.array_equal(pixels[0], pixels[-1])  # the check above can tell


# nav2_map_server test/test_constants.cpp: testmap content, lower-left first.
NAV2_TESTMAP = np.array([
    [0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
    [100, 100, 100, 100, 0, 0, 100, 100, 100, 0],
    [100, 100, 100, 100, 0, 0, 100, 100, 100, 0],
    [100, 0, 0, 0, 0, 0, 0, 0, 0, 0],
    [100, 0, 0, 0, 0, 0, 0, 0, 0, 0],
    [100, 0, 0, 0, 0, 0, 100, 100, 0, 0],
    [100, 0, 0, 0, 0, 0, 100, 100, 0, 0],
    [100, 0, 0, 0, 0, 0, 100, 100, 0, 0],
    [100, 0, 0, 0, 0, 0, 100, 100, 0, 0],
    [100, 0, 0, 0, 0, 0, 0, 0, 0, 0],
], dtype=np.int8)


def test_testmap_png_matches_nav2_reference_and_pgm(shared_maps, tmp_path):
    png_grid = load_map_server_yaml(shared_maps / "ros" / "testmap.yaml")
    assert (png_grid.origin_x, png_grid.origin_y, png_grid.origin_yaw) == (2.0, 3.0, 1.0)
    np.testing.assert_array_equal(png_grid.data, NAV2_TESTMAP)
    # Same metadata pointing at the PGM by absolute path.
    pgm_yaml = _write_yaml(tmp_path / "testmap_pgm.yaml",
                           str(shared_maps / "ros" / "testmap.pgm"),
                           resolution=0.1, origin=[2.0, 3.0, 1.0])
    pgm_grid = load_map_server_yaml(pgm_yaml)
    np.testing.assert_array_equal(pgm_grid.data, png_grid.data)
    # The rotated origin is honoured by the transforms: cell (0,0) corner at (2,3).
    corner = png_grid.grid_to_world(np.array([[0.0, 1.0]]))[0]
    assert corner == pytest.approx([2.0 + 0.1 * math.cos(1.0), 3.0 + 0.1 * math.sin(1.0)])


# ---------------------------------------------------- real Moving AI maps

MOVINGAI = [  # name, width, height, scenarios (README of ../shared/maps)
    ("arena", 49, 49, 160),
    ("lak303d", 194, 194, 1060),
    ("ht_chantry", 162, 141, 470),
    ("Berlin_0_256", 256, 256, 930),
    ("maze512-1-0", 512, 512, 11960),
    ("random512-10-0", 512, 512, 1670),
]


def _movingai_rows(path: Path) -> list[str]:
    text = path.read_bytes().decode().replace("\r", "")
    lines = text.split("\n")
    start = lines.index("map") + 1
    return [ln for ln in lines[start:] if ln]


@pytest.mark.parametrize("name,width,height,n_scen", MOVINGAI)
def test_movingai_maps_and_scenarios(shared_maps, name, width, height, n_scen):
    path = shared_maps / "movingai" / f"{name}.map"
    grid = load_map(path)
    assert (grid.width, grid.height, grid.resolution) == (width, height, 1.0)
    assert (grid.origin_x, grid.origin_y, grid.origin_yaw) == (0.0, 0.0, 0.0)
    rows = _movingai_rows(path)
    text = "".join(rows)
    n_free = text.count(".") + text.count("G")
    assert int((grid.data == 0).sum()) == n_free
    assert int((grid.data == 100).sum()) == len(text) - n_free == width * height - n_free
    # Row 0 is the first text line; x = column.
    for r in (0, height // 2, height - 1):
        assert "".join("." if v == 0 else "@" for v in grid.data[r]) == \
            rows[r].replace("G", ".").translate(str.maketrans("OTSW", "@@@@"))

    scens = load_movingai_scen(shared_maps / "movingai" / f"{name}.map.scen")
    assert len(scens) == n_scen
    assert all(isinstance(s, Scenario) for s in scens)
    assert {(s.width, s.height) for s in scens} == {(width, height)}
    sx = np.array([s.start_x for s in scens]); sy = np.array([s.start_y for s in scens])
    gx = np.array([s.goal_x for s in scens]); gy = np.array([s.goal_y for s in scens])
    assert (grid.data[sy, sx] == 0).all() and (grid.data[gy, gx] == 0).all()
    assert all(s.optimal >= 0 for s in scens)
    assert scens[0].start_cell == (scens[0].start_y, scens[0].start_x)


def test_movingai_cell_centre_world_coordinates(shared_maps):
    grid = load_movingai_map(shared_maps / "movingai" / "arena.map")
    s = load_movingai_scen(shared_maps / "movingai" / "arena.map.scen")[5]
    assert grid.cell_to_world(s.start_y, s.start_x) == pytest.approx(
        (s.start_x + 0.5, s.start_y + 0.5))
    assert grid.world_to_cell(s.goal_x + 0.5, s.goal_y + 0.5) == s.goal_cell


def test_scenario_values_parsed(shared_maps):
    first = load_movingai_scen(shared_maps / "movingai" / "Berlin_0_256.map.scen")[0]
    assert first == Scenario(0, "Berlin_0_256.map", 256, 256, 248, 165, 249, 164, 2.0)
    ht = load_movingai_scen(shared_maps / "movingai" / "ht_chantry.map.scen")[0]
    assert (ht.bucket, ht.map, ht.optimal) == (1, "maps/da2/ht_chantry.map", 5.65685)


def test_berlin_crlf_no_final_newline(shared_maps):
    path = shared_maps / "movingai" / "Berlin_0_256.map"
    raw = path.read_bytes()
    assert b"\r\n" in raw and not raw.endswith(b"\n")  # the quirk is really there
    grid = load_movingai_map(path)
    last_line = raw.split(b"\r\n")[-1].decode()
    assert len(last_line) == 256
    assert "".join("." if v == 0 else "x" for v in grid.data[-1]) == re.sub(r"[^.G]", "x",
                                                                         last_line)


# ------------------------------------------------------ synthetic Moving AI


def test_movingai_synthetic_crlf_and_terrain(tmp_path):
    path = tmp_path / "tiny.map"
    path.write_bytes(b"type octile\r\nheight 2\r\nwidth 4\r\nmap\r\n.G@O\r\nTSW.")
    grid = load_map(path)
    np.testing.assert_array_equal(grid.data, [[0, 0, 100, 100], [100, 100, 100, 0]])


def test_movingai_scen_space_separated_version_1_0(tmp_path):
    path = tmp_path / "ar.scen"
    path.write_text("version 1.0\n3 maps/ar0011sr.map 4 2 0 1 3 0 3.41421356\n\n"
                    "0\tmaps/with space.map\t4\t2\t1\t1\t2\t1\t1\n")
    scens = load_movingai_scen(path)
    assert scens == [Scenario(3, "maps/ar0011sr.map", 4, 2, 0, 1, 3, 0, 3.41421356),
                     Scenario(0, "maps/with space.map", 4, 2, 1, 1, 2, 1, 1.0)]


# ------------------------------------------------------------ broken files


@pytest.fixture
def good_pgm(tmp_path) -> Path:
    path = tmp_path / "img.pgm"
    _write_pgm(path, np.full((3, 4), 254))
    return path


def test_missing_yaml_and_missing_image(tmp_path):
    _expect_error("not found", "nothere.yaml", load_map_server_yaml, tmp_path / "nothere.yaml")
    y = _write_yaml(tmp_path / "m.yaml", "missing.pgm")
    err = _expect_error("not found", "m.yaml", load_map_server_yaml, y)
    assert "missing.pgm" in str(err)


def test_pgm_header_lies_about_size(tmp_path):
    (tmp_path / "short.pgm").write_bytes(b"P5\n10 10\n255\n" + bytes(50))
    y = _write_yaml(tmp_path / "short.yaml", "short.pgm")
    err = _expect_error(r"10 x 10.*only 50", "short.pgm", load_map_server_yaml, y)
    assert "short.yaml" in str(err)
    (tmp_path / "short2.pgm").write_text("P2\n3 3\n255\n1 2 3\n")
    y2 = _write_yaml(tmp_path / "short2.yaml", "short2.pgm")
    _expect_error("only 3", "short2.pgm", load_map_server_yaml, y2)


@pytest.mark.parametrize("override,fragment", [
    ({"mode": "fancy"}, "unknown mode"),
    ({"resolution": -0.05}, "resolution"),
    ({"resolution": 0}, "resolution"),
    ({"resolution": float("nan")}, "resolution"),
    ({"resolution": "abc"}, "resolution"),
    ({"origin": [1.0, 2.0]}, "origin"),
    ({"origin": [1.0, "x", 0.0]}, "origin"),
    ({"origin": [1.0, 2.0, float("inf")]}, "origin"),
    ({"origin": 5}, "origin"),
    ({"resolution": _DROP}, "missing.*resolution"),
    ({"image": _DROP, "negate": _DROP}, "missing.*image.*negate"),
    ({"free_thresh": 0.7}, "free_thresh.*smaller"),
    ({"negate": "maybe"}, "negate"),
    ({"image": ""}, "image"),
    ({"occupied_thresh": 5}, r"'occupied_thresh' must be a number in \[0, 1\], got 5"),
    ({"free_thresh": -3}, r"'free_thresh' must be a number in \[0, 1\], got -3"),
    ({"free_thresh": float("nan")}, "'free_thresh' must be a number in"),
    ({"resolution": 1e300}, r"'resolution' 1e\+300 m is outside the supported range"),
    ({"resolution": 1e-320}, "outside the supported range"),
    ({"resolution": 1e-5}, "outside the supported range"),
    ({"origin": [1e308, 0.0, 0.0]}, r"origin \(1e\+308, 0\) is beyond the supported"),
    ({"origin": [0.0, -2e6, 0.0]}, "is beyond the supported"),
])
def test_bad_yaml_values(tmp_path, good_pgm, override, fragment):
    y = _write_yaml(tmp_path / "bad.yaml", good_pgm.name, **override)
    _expect_error(fragment, "bad.yaml", load_map_server_yaml, y)


def test_unparsable_and_non_mapping_yaml(tmp_path):
    (tmp_path / "broken.yaml").write_text("image: [unclosed\nresolution: 0.1\n")
    _expect_error("unparsable YAML", "broken.yaml", load_map, tmp_path / "broken.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    _expect_error("mapping", "list.yaml", load_map, tmp_path / "list.yaml")


def test_unsupported_image_and_extension(tmp_path):
    (tmp_path / "img.bmp").write_bytes(b"BM" + bytes(60))
    y = _write_yaml(tmp_path / "bmp.yaml", "img.bmp")
    _expect_error("unsupported image format", "img.bmp", load_map, y)
    (tmp_path / "x.txt").write_text("hi")
    _expect_error("unknown map file type", "x.txt", load_map, tmp_path / "x.txt")


@pytest.mark.parametrize("body,fragment", [
    ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", r"line 6 \(grid row 1\) has 2"),
    ("type octile\nheight 3\nwidth 3\nmap\n...\n...\n", "height 3 but the grid has 2 rows"),
    ("type octile\nheight 1\nwidth 3\nmap\n...\n...\n", "height 1 but the grid has 2 rows"),
    ("type octile\nheight 1\nwidth 3\nmap\n.x.\n", "unknown terrain"),
    ("type octile\nwidth 3\nmap\n...\n", "no 'height'"),
    ("type octile\nheight 1\nwidth 3\n", "no 'map' line"),
])
def test_bad_movingai_map(tmp_path, body, fragment):
    path = tmp_path / "bad.map"
    path.write_text(body)
    _expect_error(fragment, "bad.map", load_movingai_map, path)


@pytest.mark.parametrize("body,fragment", [
    ("version 1\n0\tm.map\t4\t4\t0\t0\t1\t1\t1.4\n0\tm.map\t4\t4\t0\t0\t1\n", "line 3.*9 fields"),
    ("version 1\n0\tm.map\t4\t4\t0\t0\t1\t1\tabc\n", "line 2.*non-numeric"),
    ("version 1\n\n0\tm.map\t4\t4\t0\t9\t1\t1\t1\n", r"line 3.*start \(0, 9\) outside"),
    ("version 2\n", "line 1.*version"),
    ("", "line 1.*version"),
])
def test_bad_scen_lines(tmp_path, body, fragment):
    path = tmp_path / "bad.scen"
    path.write_text(body)
    _expect_error(fragment, "bad.scen", load_movingai_scen, path)


def test_thresholds_at_the_ends_of_0_1_are_accepted(tmp_path, good_pgm):
    y = _write_yaml(tmp_path / "ends.yaml", good_pgm.name, occupied_thresh=1.0, free_thresh=0.0)
    assert load_map_server_yaml(y).data.shape == (3, 4)


@pytest.mark.parametrize("make, fragment", [
    (lambda d: Path("/dev/zero"), "image file is a character device, not a regular file"),
    (lambda d: d, "image file is a directory, not a file"),
    (lambda d: d / "nothing.pgm", "not found"),
])
def test_image_that_is_not_a_regular_file_says_what_it_is(tmp_path, make, fragment):
    y = _write_yaml(tmp_path / "m.yaml", str(make(tmp_path)))
    _expect_error(fragment, "m.yaml", load_map_server_yaml, y)
    if make(tmp_path).exists():
        with pytest.raises(MapLoadError, match=fragment):
            read_image(make(tmp_path))


def _png_declaring(width: int, height: int, payload: bytes) -> bytes:
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(
            ">I", zlib.crc32(kind + body))
    return (b"\x89PNG\r\n\x1a\n"
            + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(payload, 9)) + chunk(b"IEND", b""))


def test_png_decompression_bomb_is_refused_before_decoding():
    # 15000 x 15000 declared, a few hundred bytes of file: refused from the header alone.
    bomb = _png_declaring(15000, 15000, bytes(15001 * 200))
    assert len(bomb) < 4000
    with pytest.raises(MapLoadError, match="declares 15000 x 15000 = 225000000 cells, more "
                                           "than the maximum 100000000"):
        read_png(bomb, name="bomb.png")
    assert MAX_MAP_CELLS == 10 ** 8


def test_max_cells_caps_and_raises_the_declared_size():
    rows = (b"\x00" + bytes(range(30))) * 30
    png = _png_declaring(30, 30, rows)
    with pytest.raises(MapLoadError, match="30 x 30 = 900 cells, more than the maximum 899"):
        read_png(png, max_cells=899)
    image = read_png(png, max_cells=900)
    assert image.samples.shape == (30, 30, 1) and image.samples[3, 7, 0] == 7
    pgm = b"P5\n30 30\n255\n" + bytes(900)
    with pytest.raises(MapLoadError, match="more than the maximum 899"):
        read_pnm(pgm, max_cells=899)
    assert read_pnm(pgm, max_cells=900).samples.shape == (30, 30, 1)


def test_png_with_more_data_than_declared_inflates_only_the_declared_rows():
    # A 4 x 2 image followed by a megabyte of zeros in the same stream: the loader stops at
    # the 2 * (1 + 4) bytes the header needs.
    png = _png_declaring(4, 2, b"\x00\x01\x02\x03\x04" * 2 + bytes(1 << 20))
    assert read_png(png).samples[:, :, 0].tolist() == [[1, 2, 3, 4], [1, 2, 3, 4]]


def test_huge_declared_sizes_of_pgm_and_movingai_are_refused(tmp_path):
    with pytest.raises(MapLoadError, match="declares 20000 x 20000"):
        read_pnm(b"P5\n20000 20000\n255\n" + bytes(10))
    path = tmp_path / "huge.map"
    path.write_text("type octile\nheight 20000\nwidth 20000\nmap\n....\n")
    _expect_error("declares 20000 x 20000", "huge.map", load_movingai_map, path)


def test_8_bit_images_decode_to_one_byte_samples(tmp_path):
    _write_pgm(tmp_path / "g.pgm", np.arange(256, dtype=np.uint8).reshape(16, 16))
    assert read_image(tmp_path / "g.pgm").samples.dtype == np.uint8
    png = read_png(_encode_png(np.arange(256, dtype=np.uint8).reshape(16, 16, 1), 0, 8))
    assert png.samples.dtype == np.uint8
    _write_pgm(tmp_path / "w.pgm", np.array([[0, 1000]]), maxval=1000)
    assert read_image(tmp_path / "w.pgm").samples.dtype == np.uint16


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
@pytest.mark.parametrize("negate", [False, True])
def test_every_gray_level_against_the_nav2_formula(tmp_path, mode, negate):
    """All 256 levels of an 8-bit gray image, against nav2's formula written per pixel."""
    _write_pgm(tmp_path / "all.pgm", np.arange(256).reshape(1, 256))
    y = _write_yaml(tmp_path / "all.yaml", "all.pgm", mode=mode, negate=int(negate),
                    occupied_thresh=0.65, free_thresh=0.25)
    got = load_map_server_yaml(y).data[0].tolist()
    expected = []
    for v in range(256):
        shade = v / 255.0
        occ = shade if negate else 1.0 - shade
        if mode == "raw":
            p = math.floor(shade * 255.0 + 0.5)
            expected.append(p if p <= 100 else -1)
        elif occ > 0.65:
            expected.append(100)
        elif occ < 0.25:
            expected.append(0)
        elif mode == "scale":
            expected.append(int(np.rint((occ - 0.25) / (0.65 - 0.25) * 100.0)))
        else:
            expected.append(-1)
    assert got == expected


@pytest.mark.parametrize("byte", [0x1C, 0x1D, 0x1E, 0x0B, 0x0C, 0x00, 0x7F])
def test_movingai_control_bytes_are_rejected_not_split(tmp_path, byte):
    # str.splitlines() splits on 0x1c-0x1e, 0x0b, 0x0c (and a lone CR): the row would
    # become two rows and load as another map.
    path = tmp_path / "ctrl.map"
    path.write_bytes(b"type octile\nheight 2\nwidth 4\nmap\n..@." + bytes([byte])
                     + b"\n....\n")
    _expect_error(f"line 5: control byte 0x{byte:02x} at column 5", "ctrl.map",
                  load_movingai_map, path)


def test_movingai_splits_on_newline_and_crlf_only(tmp_path):
    path = tmp_path / "nl.map"
    path.write_bytes(b"type octile\r\nheight 2\nwidth 3\r\nmap\n.@.\r\n@..")
    assert load_movingai_map(path).data.tolist() == [[0, 100, 0], [100, 0, 0]]
    path.write_bytes(b"type octile\nheight 2\nwidth 3\nmap\n.\r@.\n@..\n")  # a lone CR
    _expect_error("line 5: control byte 0x0d at column 2", "nl.map", load_movingai_map, path)
    scen = tmp_path / "s.scen"
    scen.write_bytes(b"version 1\n0\tm.map\t4\t4\t0\t0\t1\x1c\t1\t1.4\n")
    _expect_error("control byte 0x1c", "s.scen", load_movingai_scen, scen)


def test_missing_movingai_files(tmp_path):
    _expect_error("not found", "gone.map", load_map, tmp_path / "gone.map")
    _expect_error("not found", "gone.scen", load_movingai_scen, tmp_path / "gone.scen")


# ------------------------------------------------------------- round trip


def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(7)
    data = rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=(23, 37))
    grid = GridMap(width=37, height=23, resolution=0.025, origin_x=-1.2345678901,
                   origin_y=3.3e-7, origin_yaw=-2.5, data=data)
    image = save_map_server_yaml(grid, tmp_path / "rt.yaml")
    assert image == tmp_path / "rt.pgm" and image.is_file()
    meta = yaml.safe_load((tmp_path / "rt.yaml").read_text())
    assert meta["mode"] == "trinary" and meta["image"] == "rt.pgm"
    assert (meta["occupied_thresh"], meta["free_thresh"]) == (0.65, 0.196)
    back = load_map(tmp_path / "rt.yaml")
    assert (back.width, back.height, back.resolution) == (37, 23, 0.025)
    assert (back.origin_x, back.origin_y, back.origin_yaw) == (-1.2345678901, 3.3e-7, -2.5)
    np.testing.assert_array_equal(back.data, data)
    # Written like nav2's saver: grid row 0 is the LAST image row.
    pixels = _pgm_bytes_independent(image)
    np.testing.assert_array_equal(pixels[::-1], np.select(
        [data == 0, data == 100], [254, 0], 205))


def test_save_intermediate_values_like_nav2_saver(tmp_path):
    data = np.array([[0, 20, 21, 64, 65, 100, -1]], dtype=np.int8)
    grid = GridMap(width=7, height=1, resolution=1.0, data=data)
    save_map_server_yaml(grid, tmp_path / "m.yaml", image_name="custom.pgm")
    np.testing.assert_array_equal(_pgm_bytes_independent(tmp_path / "custom.pgm")[0],
                                  [254, 254, 205, 205, 0, 0, 205])
    np.testing.assert_array_equal(load_map(tmp_path / "m.yaml").data[0],
                                  [0, 0, -1, -1, 100, 100, -1])


# ------------------------------------------------------- modes and negate

PIXELS = np.array([[0, 50, 100, 128, 200, 254, 255]])
# occ = 1 - p/255 = 1, .804, .608, .498, .216, .0039, 0 ; thresholds .65/.196
EXPECTED = {
    ("trinary", 0): [100, 100, -1, -1, -1, 0, 0],
    # rint((occ - .196) / (.65 - .196) * 100): 90.7 -> 91, 66.5 -> 67, 4.3 -> 4
    ("scale", 0): [100, 100, 91, 67, 4, 0, 0],
    # negate: occ = p/255 = 0, .196078 (> .196 so not free), .39, .50, .78, ...
    ("trinary", 1): [0, -1, -1, -1, 100, 100, 100],
    # .392 -> 43.4 -> 43 ; .502 -> 67.4 -> 67
    ("scale", 1): [0, 0, 43, 67, 100, 100, 100],
    # raw: the pixel value itself when 0..100, else unknown; negate ignored
    ("raw", 0): [0, 50, 100, -1, -1, -1, -1],
    ("raw", 1): [0, 50, 100, -1, -1, -1, -1],
}


@pytest.mark.parametrize("mode,negate", sorted(EXPECTED))
@pytest.mark.parametrize("variant", ["P5", "P2", "P5-16bit"])
def test_modes_and_negate_on_pgm(tmp_path, mode, negate, variant):
    path = tmp_path / "img.pgm"
    if variant == "P5-16bit":
        _write_pgm(path, PIXELS * 257, maxval=65535)
    else:
        _write_pgm(path, PIXELS, plain=(variant == "P2"))
    y = _write_yaml(tmp_path / "m.yaml", "img.pgm", mode=mode, negate=negate)
    grid = load_map_server_yaml(y)
    np.testing.assert_array_equal(grid.data[0], EXPECTED[(mode, negate)])


def test_mode_absent_means_trinary_and_bool_negate(tmp_path):
    _write_pgm(tmp_path / "img.pgm", PIXELS)
    y = _write_yaml(tmp_path / "m.yaml", "img.pgm", negate=True)
    assert "mode" not in yaml.safe_load(y.read_text())
    np.testing.assert_array_equal(load_map(y).data[0], EXPECTED[("trinary", 1)])


def test_alpha_handling_trinary_and_scale(tmp_path):
    # RGBA: opaque white, opaque black, transparent white, half-transparent gray.
    rgba = np.array([[[255, 255, 255, 255], [0, 0, 0, 255], [255, 255, 255, 0],
                      [128, 128, 128, 128]]], dtype=np.uint8)
    (tmp_path / "a.png").write_bytes(_encode_png(rgba, 6))
    # Trinary averages alpha in as a 4th channel (nav2): black opaque -> shade .25,
    # transparent white -> shade .75 -> occ .25 -> unknown.
    tri = load_map(_write_yaml(tmp_path / "t.yaml", "a.png", mode="trinary")).data[0]
    np.testing.assert_array_equal(tri, [0, 100, -1, -1])
    # Scale: any transparency -> unknown; opaque pixels use R, G, B only.
    sca = load_map(_write_yaml(tmp_path / "s.yaml", "a.png", mode="scale")).data[0]
    np.testing.assert_array_equal(sca, [0, 100, -1, -1])
    # Raw ignores alpha.
    raw = load_map(_write_yaml(tmp_path / "r.yaml", "a.png", mode="raw")).data[0]
    np.testing.assert_array_equal(raw, [-1, 0, -1, -1])


def test_rgb_channels_are_averaged(tmp_path):
    rgb = np.array([[[255, 0, 0], [255, 255, 0], [30, 60, 90]]], dtype=np.uint8)
    (tmp_path / "c.png").write_bytes(_encode_png(rgb, 2))
    grid = load_map(_write_yaml(tmp_path / "c.yaml", "c.png", mode="raw"))
    # means 85, 170, 60 -> raw keeps only 0..100
    np.testing.assert_array_equal(grid.data[0], [85, -1, 60])


# ------------------------------------------------------------ PNG decoder

def _random(shape, high, seed=0):
    return np.random.default_rng(seed).integers(0, high + 1, size=shape)


@pytest.mark.parametrize("color_type,depth,channels", [
    (0, 8, 1), (0, 16, 1), (0, 1, 1), (0, 2, 1), (0, 4, 1),
    (2, 8, 3), (2, 16, 3), (4, 8, 2), (4, 16, 2), (6, 8, 4), (6, 16, 4),
])
def test_png_direct_colour_types(color_type, depth, channels):
    samples = _random((11, 13, channels), (1 << depth) - 1, seed=depth + color_type)
    image = read_png(_encode_png(samples, color_type, depth))
    assert image.maxval == (1 << depth) - 1
    assert image.samples.shape == (11, 13, channels)
    np.testing.assert_array_equal(image.samples, samples)


@pytest.mark.parametrize("depth", [1, 2, 4, 8])
def test_png_palette_with_and_without_trns(depth):
    n = min(1 << depth, 7)
    palette = _random((n, 3), 255, seed=3)
    index = _random((9, 10), n - 1, seed=4)
    image = read_png(_encode_png(index, 3, depth, palette=palette))
    np.testing.assert_array_equal(image.samples, palette[index])
    alpha = bytes([0, 128])  # first two entries get alpha, the rest stay opaque
    image = read_png(_encode_png(index, 3, depth, palette=palette, trns=alpha))
    expected_alpha = np.array([0, 128] + [255] * (n - 2))[index]
    np.testing.assert_array_equal(image.samples[..., :3], palette[index])
    np.testing.assert_array_equal(image.samples[..., 3], expected_alpha)


def test_png_gray_trns_key_becomes_alpha():
    gray = np.array([[0, 7, 255, 7]])
    image = read_png(_encode_png(gray, 0, 8, trns=struct.pack(">H", 7)))
    np.testing.assert_array_equal(image.samples[0], [[0, 255], [7, 0], [255, 255], [7, 0]])


def test_png_errors_are_clear(tmp_path):
    good = _encode_png(np.zeros((2, 2)), 0)
    _expect_error("interlaced", "x.png", read_png, _encode_png(np.zeros((2, 2)), 0,
                                                                interlace=1), "x.png")
    corrupt = bytearray(good)
    corrupt[40] ^= 0xFF  # inside the first IDAT
    _expect_error("CRC mismatch", "x.png", read_png, bytes(corrupt), "x.png")
    _expect_error("IEND", "x.png", read_png, good[:-12], "x.png")
    _expect_error("colour type 2 with bit depth 4", "x.png", read_png,
                  good[:8] + _chunk_ihdr(2, 2, 4, 2) + good[33:], "x.png")


def _chunk_ihdr(w: int, h: int, depth: int, ct: int) -> bytes:
    body = struct.pack(">IIBBBBB", w, h, depth, ct, 0, 0, 0)
    return struct.pack(">I", 13) + b"IHDR" + body + struct.pack(">I", zlib.crc32(b"IHDR" + body))


def test_png_paeth_ties_and_larger_image():
    # Rows 4 and 9 are Paeth-filtered by _encode_png. a = left, b = up, c = up-left.
    # Row 4 over row 3: every byte has pb == pc < pa (the tie goes to b = up);
    # row 9 over row 8: pa == pc < pb (the tie goes to a = left).
    gray = np.zeros((10, 16), dtype=np.uint8)
    gray[3], gray[4] = np.tile([10, 6], 8), np.tile([12, 4], 8)
    gray[8], gray[9] = np.tile([10, 12], 8), np.tile([6, 16], 8)
    np.testing.assert_array_equal(read_png(_encode_png(gray, 0)).samples[..., 0], gray)
    rgb = _random((40, 33, 3), 255, seed=11)
    np.testing.assert_array_equal(read_png(_encode_png(rgb, 2)).samples, rgb)
