"""Map loaders: ROS map_server YAML + image, and Moving AI ``.map`` / ``.scen``.

Everything here is plain Python over numpy (plus PyYAML for the map_server
metadata). Images are decoded by two small readers in this module -- PGM/PPM
(``P2``/``P5``/``P3``/``P6``, 8 or 16 bit) and PNG (zlib + numpy) -- so loading a
map never needs Pillow or any other imaging library.

Grid convention (see :mod:`biastar_ms_ros.planning.grid`): the returned
``GridMap.data`` is int8 ``(height, width)`` with row 0 at the map origin.

* map_server maps: image row 0 is the TOP of the picture, i.e. the highest
  ``y``, so ``grid row = height - 1 - image row`` (exactly like
  ``nav2_map_server`` filling ``OccupancyGrid.data``).
* Moving AI maps: resolution 1 cell = 1 unit, origin ``(0, 0, 0)``; row 0 is the
  first text line, ``x`` is the column and ``y`` the row, so cell
  ``(row=y, col=x)`` has its centre at world ``(x + 0.5, y + 0.5)``.

Every problem with an input file raises :class:`MapLoadError` (a
``ValueError``) whose message names the file and says what is wrong.
"""
from __future__ import annotations

import math
import os
import re
import stat
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from biastar_ms_ros.planning.grid import (MAX_ABS_ORIGIN_M, MAX_RESOLUTION_M, MIN_RESOLUTION_M,
                                          GridMap)

__all__ = [
    "Image",
    "MAX_MAP_CELLS",
    "MapLoadError",
    "MapServerParams",
    "Scenario",
    "load_map",
    "load_map_server_yaml",
    "read_map_server_yaml",
    "occupancy_from_image",
    "save_map_server_yaml",
    "load_movingai_map",
    "load_movingai_scen",
    "read_image",
    "read_pnm",
    "read_png",
]

#: map_server modes (``mode:`` key); ``trinary`` when the key is absent.
MAP_MODES = ("trinary", "scale", "raw")

#: GraphicsMagick as shipped with Ubuntu (what nav2 links) is built with 16-bit
#: quantums; nav2 computes ``shade = mean(quantums) / MaxRGB`` in that scale.
_QUANTUM_MAX = 65535.0

#: Pixel values nav2's map_saver writes in trinary mode.
_PGM_FREE, _PGM_OCCUPIED, _PGM_UNKNOWN = 254, 0, 205

#: Largest map a loader decodes by default (width x height, cells): 10^8 = 10000 x 10000.
#: The size an image or ``.map`` declares is checked against it before anything is decoded or
#: allocated (a 252 KB PNG can declare 15000 x 15000 pixels). Every loader takes
#: ``max_cells`` to raise it (the CLI's ``--max-map-cells``).
MAX_MAP_CELLS = 10 ** 8

_MOVINGAI_PASSABLE = frozenset(".G")
_MOVINGAI_BLOCKED = frozenset("@OTSW")


class MapLoadError(ValueError):
    """A map, image or scenario file is missing, malformed or inconsistent."""


# =============================================================================
# Images
# =============================================================================
@dataclass
class Image:
    """A decoded raster image.

    Attributes:
        samples: ``(H, W, C)``, uint8 when ``maxval <= 255`` (one byte per sample),
            else uint16; row 0 is the top of the picture. ``C`` is
            1 (gray), 2 (gray + alpha), 3 (RGB) or 4 (RGBA).
        maxval: the value of a full-intensity sample (255 for 8-bit images).
    """

    samples: np.ndarray
    maxval: int

    @property
    def has_alpha(self) -> bool:
        """Whether the last channel is an alpha (opacity, maxval = opaque) channel."""
        return self.samples.shape[2] in (2, 4)

    @property
    def width(self) -> int:
        return int(self.samples.shape[1])

    @property
    def height(self) -> int:
        return int(self.samples.shape[0])


_PNM_CHANNELS = {b"P2": 1, b"P5": 1, b"P3": 3, b"P6": 3}
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _check_cells(name: str, width: int, height: int, max_cells: int | None) -> None:
    """Raise :class:`MapLoadError` when a declared size exceeds ``max_cells``."""
    cap = MAX_MAP_CELLS if max_cells is None else int(max_cells)
    if width * height > cap:
        raise MapLoadError(
            f"{name}: declares {width} x {height} = {width * height} cells, more than the "
            f"maximum {cap} (raise it with max_cells / --max-map-cells if this map is real)")


def _regular_file(path: Path, what: str) -> int:
    """Size in bytes of ``path``; :class:`MapLoadError` saying what it is when it is
    missing or not a regular file (a directory, ``/dev/zero``, a FIFO)."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise MapLoadError(f"{path}: {what} file not found") from None
    except OSError as exc:
        raise MapLoadError(f"{path}: cannot read {what} file ({exc})") from None
    if stat.S_ISDIR(st.st_mode):
        raise MapLoadError(f"{path}: {what} file is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        kind = ("a character device" if stat.S_ISCHR(st.st_mode) else
                "a block device" if stat.S_ISBLK(st.st_mode) else
                "a FIFO" if stat.S_ISFIFO(st.st_mode) else
                "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        raise MapLoadError(f"{path}: {what} file is {kind}, not a regular file")
    return int(st.st_size)


def _read_regular(path: Path, what: str, max_bytes: int) -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (else :class:`MapLoadError`)."""
    size = _regular_file(path, what)
    if size > max_bytes:
        raise MapLoadError(f"{path}: {what} file has {size} bytes, more than the {max_bytes} "
                           "a map of the maximum size can take")
    try:
        with open(path, "rb") as f:
            return f.read(max_bytes + 1)
    except OSError as exc:
        raise MapLoadError(f"{path}: cannot read {what} file ({exc})") from None


def _max_file_bytes(max_cells: int | None) -> int:
    """Largest map file worth reading for a cap of ``max_cells`` cells: a plain-text PGM
    takes up to 6 bytes a sample, an RGBA image 8, plus headers."""
    return 8 * (MAX_MAP_CELLS if max_cells is None else int(max_cells)) + (1 << 20)


def read_image(path: str | Path, max_cells: int | None = None) -> Image:
    """Read a PGM/PPM or PNG image, recognised by its first bytes (not its name).

    ``max_cells`` caps the declared width x height (default :data:`MAX_MAP_CELLS`).
    """
    path = Path(path)
    raw = _read_regular(path, "image", _max_file_bytes(max_cells))
    if raw.startswith(_PNG_SIGNATURE):
        return read_png(raw, name=str(path), max_cells=max_cells)
    if raw[:2] in _PNM_CHANNELS:
        return read_pnm(raw, name=str(path), max_cells=max_cells)
    raise MapLoadError(
        f"{path}: unsupported image format (first bytes {raw[:8]!r}); "
        "only PGM/PPM (P2, P3, P5, P6) and PNG are supported")


# --------------------------------------------------------------------- PGM/PPM
_PNM_TOKEN = re.compile(rb"\s*(?:#[^\n\r]*[\n\r]\s*)*(\S+)")
_PNM_COMMENT = re.compile(rb"#[^\n\r]*")


def read_pnm(raw: bytes, name: str = "<bytes>", max_cells: int | None = None) -> Image:
    """Decode a netpbm gray (``P2``/``P5``) or colour (``P3``/``P6``) image.

    Supports maxval 1..65535 (2 bytes per sample, big-endian, above 255) and
    ``#`` comments in the header. Bytes after the first image are ignored (a
    netpbm file may hold several images). ``name`` is used in error messages.
    """
    magic = raw[:2]
    if magic not in _PNM_CHANNELS:
        raise MapLoadError(f"{name}: not a PGM/PPM file (magic {magic!r})")
    channels = _PNM_CHANNELS[magic]
    pos = 2
    header: list[int] = []
    for what in ("width", "height", "maxval"):
        m = _PNM_TOKEN.match(raw, pos)
        if m is None:
            raise MapLoadError(f"{name}: truncated {magic.decode()} header (no {what})")
        try:
            value = int(m.group(1))
        except ValueError:
            raise MapLoadError(
                f"{name}: bad {what} {m.group(1)[:20]!r} in {magic.decode()} header") from None
        header.append(value)
        pos = m.end()
    width, height, maxval = header
    if width <= 0 or height <= 0:
        raise MapLoadError(f"{name}: image size {width} x {height} must be positive")
    if not 0 < maxval < 65536:
        raise MapLoadError(f"{name}: maxval {maxval} outside 1..65535")
    _check_cells(name, width, height, max_cells)
    count = width * height * channels

    if magic in (b"P5", b"P6"):
        pos += 1  # exactly one whitespace byte separates the header from the raster
        itemsize = 1 if maxval < 256 else 2
        needed = count * itemsize
        available = len(raw) - pos
        if available < needed:
            raise MapLoadError(
                f"{name}: header says {width} x {height} (maxval {maxval}) = {needed} bytes "
                f"of pixel data but only {max(available, 0)} follow (truncated file or "
                "wrong size in the header)")
        dtype = np.uint8 if itemsize == 1 else np.dtype(">u2")
        flat = np.frombuffer(raw, dtype=dtype, count=count, offset=pos)
    else:
        text = _PNM_COMMENT.sub(b" ", raw[pos:])
        tokens = text.split()
        if len(tokens) < count:
            raise MapLoadError(
                f"{name}: header says {width} x {height} = {count} samples but only "
                f"{len(tokens)} follow (truncated file or wrong size in the header)")
        try:
            flat = np.array([int(t) for t in tokens[:count]], dtype=np.int64)
        except ValueError:
            raise MapLoadError(f"{name}: non-numeric sample in plain {magic.decode()} data") from None
    if flat.size and (flat.min() < 0 or flat.max() > maxval):
        raise MapLoadError(f"{name}: sample value {int(flat.max())} exceeds maxval {maxval}")
    samples = flat.astype(np.uint8 if maxval < 256 else np.uint16).reshape(height, width, channels)
    return Image(samples=samples, maxval=maxval)


# ------------------------------------------------------------------------- PNG
# Allowed bit depths per colour type (PNG spec, table 11.1) and channel counts.
_PNG_DEPTHS = {0: (1, 2, 4, 8, 16), 2: (8, 16), 3: (1, 2, 4, 8), 4: (8, 16), 6: (8, 16)}
_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}


def read_png(raw: bytes, name: str = "<bytes>", max_cells: int | None = None) -> Image:
    """Decode a non-interlaced PNG with zlib + numpy.

    Supported: colour types gray, gray+alpha, RGB, RGBA and palette; every bit
    depth the PNG spec allows for them (1/2/4/8/16); the five row filters;
    ``tRNS`` transparency (turned into an alpha channel). Palette images are
    expanded to RGB(A) with maxval 255. Interlaced (Adam7) images are rejected
    with a clear :class:`MapLoadError`. ``name`` is used in error messages. The declared
    size is checked against ``max_cells`` (default :data:`MAX_MAP_CELLS`) before the
    image data is inflated, and inflation stops at the size the header declares.
    """
    if not raw.startswith(_PNG_SIGNATURE):
        raise MapLoadError(f"{name}: not a PNG file")
    pos = len(_PNG_SIGNATURE)
    ihdr: bytes | None = None
    palette: bytes | None = None
    trns: bytes | None = None
    idat: list[bytes] = []
    seen_end = False
    while pos < len(raw):
        if pos + 8 > len(raw):
            raise MapLoadError(f"{name}: truncated PNG chunk header at byte {pos}")
        length, ctype = struct.unpack(">I4s", raw[pos:pos + 8])
        body = raw[pos + 8:pos + 8 + length]
        crc_bytes = raw[pos + 8 + length:pos + 12 + length]
        if len(body) != length or len(crc_bytes) != 4:
            raise MapLoadError(f"{name}: truncated PNG chunk {ctype!r}")
        if zlib.crc32(ctype + body) != struct.unpack(">I", crc_bytes)[0]:
            raise MapLoadError(f"{name}: CRC mismatch in PNG chunk {ctype!r} (corrupt file)")
        pos += 12 + length
        if ctype == b"IHDR":
            ihdr = body
        elif ctype == b"PLTE":
            palette = body
        elif ctype == b"tRNS":
            trns = body
        elif ctype == b"IDAT":
            idat.append(body)
        elif ctype == b"IEND":
            seen_end = True
            break
        elif ctype[:1].isupper():  # critical chunk we do not know
            raise MapLoadError(f"{name}: unsupported critical PNG chunk {ctype!r}")
    if ihdr is None or len(ihdr) != 13:
        raise MapLoadError(f"{name}: PNG has no valid IHDR chunk")
    if not seen_end:
        raise MapLoadError(f"{name}: PNG has no IEND chunk (truncated file)")
    if not idat:
        raise MapLoadError(f"{name}: PNG has no IDAT (image data) chunk")
    width, height, depth, ctype_, compression, filter_method, interlace = struct.unpack(
        ">IIBBBBB", ihdr)
    if width == 0 or height == 0:
        raise MapLoadError(f"{name}: PNG size {width} x {height} must be positive")
    if ctype_ not in _PNG_DEPTHS or depth not in _PNG_DEPTHS[ctype_]:
        raise MapLoadError(
            f"{name}: unsupported PNG colour type {ctype_} with bit depth {depth}")
    if compression != 0 or filter_method != 0:
        raise MapLoadError(f"{name}: unknown PNG compression/filter method")
    if interlace != 0:
        raise MapLoadError(
            f"{name}: interlaced (Adam7) PNG is not supported; re-save it non-interlaced")
    _check_cells(name, width, height, max_cells)
    channels = _PNG_CHANNELS[ctype_]
    stride = (width * channels * depth + 7) // 8
    bpp = max(1, channels * depth // 8)
    try:  # never inflate more than the declared size needs
        data = zlib.decompressobj().decompress(b"".join(idat), height * (stride + 1))
    except zlib.error as exc:
        raise MapLoadError(f"{name}: corrupt PNG image data ({exc})") from None
    if len(data) < height * (stride + 1):
        raise MapLoadError(
            f"{name}: PNG image data has {len(data)} bytes, expected "
            f"{height * (stride + 1)} for {width} x {height}")
    rows = _png_unfilter(data, height, stride, bpp, name)

    if depth == 16:
        values = rows.view(">u2").reshape(height, width, channels)
    elif depth == 8:
        values = rows.reshape(height, width, channels)
    else:  # 1, 2 or 4 bits, one channel (gray or palette index)
        bits = np.unpackbits(rows, axis=1)[:, :width * depth].reshape(height, width, depth)
        weights = (1 << np.arange(depth - 1, -1, -1)).astype(np.uint8)
        values = (bits * weights).sum(axis=2, dtype=np.uint8)[..., None]
    values = values.astype(np.uint8 if depth <= 8 else np.uint16)
    maxval = (1 << depth) - 1

    if ctype_ == 3:
        if palette is None or len(palette) % 3 or not palette:
            raise MapLoadError(f"{name}: palette PNG without a valid PLTE chunk")
        table = np.frombuffer(palette, dtype=np.uint8).reshape(-1, 3)
        if trns is not None:
            alpha = np.full(len(table), 255, dtype=np.uint8)
            n = min(len(trns), len(table))
            alpha[:n] = np.frombuffer(trns[:n], dtype=np.uint8)
            table = np.concatenate([table, alpha[:, None]], axis=1)
        index = values[..., 0]
        if index.max() >= len(table):
            raise MapLoadError(
                f"{name}: palette index {int(index.max())} outside the {len(table)}-entry PLTE")
        return Image(samples=table[index], maxval=255)
    if trns is not None and ctype_ in (0, 2):
        key = np.frombuffer(trns, dtype=">u2")
        if key.size != channels:
            raise MapLoadError(f"{name}: bad tRNS chunk length {len(trns)}")
        opaque = (~np.all(values == key.astype(values.dtype), axis=2) if key.max() <= maxval
                  else np.ones(values.shape[:2], dtype=bool))  # a key no sample can match
        alpha = np.where(opaque, maxval, 0).astype(values.dtype)
        values = np.concatenate([values, alpha[..., None]], axis=2)
    return Image(samples=values, maxval=maxval)


def _png_unfilter(data: bytes, height: int, stride: int, bpp: int, name: str) -> np.ndarray:
    """Undo the PNG per-row filters; returns uint8 ``(height, stride)``.

    None/Sub/Up are vectorised; Average and Paeth need the reconstructed left
    byte, so those rows are reconstructed in a plain Python loop (fine for map
    images; a few seconds for a 16-megapixel all-Paeth picture).
    """
    buf = np.frombuffer(data, dtype=np.uint8, count=height * (stride + 1)).reshape(
        height, stride + 1)
    kinds = buf[:, 0]
    out = np.zeros((height, stride), dtype=np.uint8)
    prior = np.zeros(stride, dtype=np.uint8)
    for r in range(height):
        line = buf[r, 1:]
        kind = int(kinds[r])
        if kind == 0:
            cur = line.copy()
        elif kind == 1:
            # Sub: cumulative sum mod 256 over bytes bpp apart.
            padded = np.zeros(-(-stride // bpp) * bpp, dtype=np.uint8)
            padded[:stride] = line
            cur = np.cumsum(padded.reshape(-1, bpp), axis=0, dtype=np.uint8).reshape(-1)[:stride]
        elif kind == 2:
            cur = line + prior  # uint8 wraps mod 256
        elif kind in (3, 4):
            cur_b = bytearray(line.tobytes())
            up = prior.tobytes()
            if kind == 3:
                for i in range(stride):
                    left = cur_b[i - bpp] if i >= bpp else 0
                    cur_b[i] = (cur_b[i] + ((left + up[i]) >> 1)) & 0xFF
            else:
                for i in range(stride):
                    if i >= bpp:
                        a, c = cur_b[i - bpp], up[i - bpp]
                    else:
                        a = c = 0
                    b = up[i]
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if (pa <= pb and pa <= pc) else (b if pb <= pc else c)
                    cur_b[i] = (cur_b[i] + pred) & 0xFF
            cur = np.frombuffer(bytes(cur_b), dtype=np.uint8)
        else:
            raise MapLoadError(f"{name}: bad PNG filter type {kind} in row {r}")
        out[r] = cur
        prior = out[r]
    return out


# =============================================================================
# map_server YAML
# =============================================================================
@dataclass
class MapServerParams:
    """The content of a map_server YAML file (nav2 ``LoadParameters``).

    Attributes:
        image: absolute or YAML-relative path resolved to a full path.
        resolution: metres per cell.
        origin: ``(x, y, yaw)`` of the outer corner of the lower-left cell
            (metres, metres, radians) in the map frame.
        negate, occupied_thresh, free_thresh, mode: as in the YAML.
    """

    image: Path
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str = "trinary"


def _number(value: Any) -> float | None:
    """A YAML scalar as float (numbers or numeric strings, like yaml-cpp ``as<double>``)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return None
    return None


def read_map_server_yaml(path: str | Path) -> MapServerParams:
    """Parse and validate a map_server YAML file (nav2 ``loadMapYaml`` semantics).

    Required keys (as in nav2): ``image``, ``resolution``, ``origin`` (exactly 3
    numbers), ``negate`` (int or bool), ``occupied_thresh``, ``free_thresh``.
    ``mode`` is optional (default ``trinary``; ``scale``/``raw``, case-insensitive
    like nav2). A relative ``image`` is relative to the YAML file's folder.

    Stricter than nav2 (which would load garbage silently): ``resolution`` must
    lie in the range the pipeline handles (``grid.MIN_RESOLUTION_M`` ..
    ``grid.MAX_RESOLUTION_M``), origin values finite and within
    ``grid.MAX_ABS_ORIGIN_M``, thresholds in [0, 1] with
    ``free_thresh < occupied_thresh``.
    """
    import yaml  # PyYAML: python3-yaml on apt, shipped with the ROS wheels

    path = Path(path)
    try:
        text = _read_regular(path, "map YAML", 1 << 20).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MapLoadError(f"{path}: cannot read map YAML file ({exc})") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MapLoadError(f"{path}: unparsable YAML ({exc})".replace("\n", " ")) from None
    if not isinstance(doc, dict):
        raise MapLoadError(f"{path}: map YAML must be a mapping of keys, got {type(doc).__name__}")

    required = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
    missing = [k for k in required if k not in doc]
    if missing:
        raise MapLoadError(f"{path}: missing required key(s) {', '.join(missing)}")

    image = doc["image"]
    if not isinstance(image, str) or not image.strip():
        raise MapLoadError(f"{path}: 'image' must be a non-empty file name, got {image!r}")
    image_path = Path(image)
    if not image_path.is_absolute():
        image_path = path.parent / image_path

    resolution = _number(doc["resolution"])
    if resolution is None or not math.isfinite(resolution) or resolution <= 0.0:
        raise MapLoadError(
            f"{path}: 'resolution' must be a finite number > 0 (metres per cell), "
            f"got {doc['resolution']!r}")
    if not MIN_RESOLUTION_M <= resolution <= MAX_RESOLUTION_M:
        raise MapLoadError(
            f"{path}: 'resolution' {resolution:.6g} m is outside the supported range "
            f"[{MIN_RESOLUTION_M:g}, {MAX_RESOLUTION_M:g}] m per cell")

    origin = doc["origin"]
    values = [_number(v) for v in origin] if isinstance(origin, (list, tuple)) else []
    if len(values) != 3 or any(v is None or not math.isfinite(v) for v in values):
        raise MapLoadError(
            f"{path}: bad origin {origin!r}: must be a list of 3 finite numbers [x, y, yaw]")
    if max(abs(values[0]), abs(values[1])) > MAX_ABS_ORIGIN_M:  # type: ignore[arg-type]
        raise MapLoadError(
            f"{path}: origin ({values[0]:.6g}, {values[1]:.6g}) is beyond the supported "
            f"+-{MAX_ABS_ORIGIN_M:g} m")

    negate = doc["negate"]
    if isinstance(negate, bool):
        negate_flag = negate
    elif isinstance(negate, int):
        negate_flag = negate != 0
    else:
        raise MapLoadError(f"{path}: 'negate' must be 0/1 or true/false, got {negate!r}")

    thresholds = {}
    for key in ("occupied_thresh", "free_thresh"):
        value = _number(doc[key])
        if value is None or not 0.0 <= value <= 1.0:  # NaN fails the comparison too
            raise MapLoadError(f"{path}: '{key}' must be a number in [0, 1], got {doc[key]!r}")
        thresholds[key] = value
    if not thresholds["free_thresh"] < thresholds["occupied_thresh"]:
        raise MapLoadError(
            f"{path}: free_thresh ({thresholds['free_thresh']}) must be smaller than "
            f"occupied_thresh ({thresholds['occupied_thresh']})")

    mode = doc.get("mode", "trinary")
    mode_name = mode.lower() if isinstance(mode, str) else None
    if mode_name not in MAP_MODES:
        raise MapLoadError(
            f"{path}: unknown mode {mode!r}; expected one of {', '.join(MAP_MODES)}")

    return MapServerParams(
        image=image_path, resolution=resolution,
        origin=(values[0], values[1], values[2]),  # type: ignore[arg-type]
        negate=negate_flag, occupied_thresh=thresholds["occupied_thresh"],
        free_thresh=thresholds["free_thresh"], mode=mode_name)


def occupancy_from_image(image: Image, mode: str = "trinary", negate: bool = False,
                         occupied_thresh: float = 0.65, free_thresh: float = 0.196
                         ) -> np.ndarray:
    """Image -> int8 occupancy ``(H, W)`` in IMAGE row order (row 0 = top).

    Exactly nav2 ``loadMapFromFile``, pixel by pixel:

    * ``shade`` = mean of the R, G, B quantums / MaxRGB (gray: R = G = B); in
      trinary mode an image with alpha averages the alpha in as a 4th channel
      (alpha = opaque at max). ``occ = shade if negate else 1 - shade``.
    * trinary: ``occ > occupied_thresh`` -> 100, ``occ < free_thresh`` -> 0,
      else -1.
    * scale: any transparency -> -1; ``occ > occupied_thresh`` -> 100;
      ``occ < free_thresh`` -> 0; else
      ``rint((occ - free) / (occupied - free) * 100)`` (round half to even).
    * raw: ``round(shade * 255)`` (half away from zero) if in 0..100, else -1;
      ``negate`` and the thresholds are ignored (as in nav2).
    """
    if mode not in MAP_MODES:
        raise ValueError(f"unknown map mode {mode!r}")
    # The formula depends on a pixel only through one integer, its key: the colour sum
    # (gray counts as R = G = B), plus the alpha where trinary averages it in. It is
    # evaluated once per possible key (a lookup table) and the table is indexed with the
    # keys, so a map costs one byte per pixel for gray images (the usual case) instead of
    # float64 temporaries.
    samples = image.samples
    scale_q = _QUANTUM_MAX / image.maxval  # 257 for 8-bit, 1 for 16-bit (GraphicsMagick Q16)
    n_colour = 1 if samples.shape[2] <= 2 else 3
    with_alpha = mode == "trinary" and image.has_alpha
    if n_colour == 1 and not with_alpha:
        key, weight = samples[..., 0], 3  # the key is the gray sample itself
    else:
        wide = np.uint16 if image.maxval <= 255 else np.uint32
        key = samples[..., 0].astype(wide) * (3 // n_colour)
        for ch in range(1, n_colour):
            key += samples[..., ch]
        if with_alpha:
            key += samples[..., -1]
        weight = 1
    n_keys = (3 * image.maxval + (image.maxval if with_alpha else 0)) // weight + 1
    keys = np.arange(n_keys, dtype=np.float64) * weight * scale_q
    shade = (keys / 4.0 if with_alpha else keys / 3.0) / _QUANTUM_MAX
    occ = shade if negate else 1.0 - shade

    table = np.full(n_keys, -1, dtype=np.int8)
    if mode == "raw":
        percent = np.floor(shade * 255.0 + 0.5)
        ok = (percent >= 0) & (percent <= 100)
        table[ok] = percent[ok].astype(np.int8)
        return table[key]
    occupied = occ > occupied_thresh
    free = ~occupied & (occ < free_thresh)
    table[occupied] = 100
    table[free] = 0
    if mode == "scale":
        middle = ~occupied & ~free
        table[middle] = np.rint((occ[middle] - free_thresh)
                                / (occupied_thresh - free_thresh) * 100.0).astype(np.int8)
    out = table[key]
    if mode == "scale" and image.has_alpha:
        out[samples[..., -1] < image.maxval] = -1
    return out


def load_map_server_yaml(path: str | Path, max_cells: int | None = None) -> GridMap:
    """Load a ROS map_server map (YAML + PGM/PNG image) into a :class:`GridMap`.

    Semantics are nav2_map_server's (``map_io.cpp``): see
    :func:`read_map_server_yaml` for the keys and :func:`occupancy_from_image`
    for the pixel -> occupancy rule. Grid row ``height - 1 - r`` holds image row
    ``r`` (image top = highest ``y``). The origin ``(x, y, yaw)`` is copied from
    the YAML (metres, radians); ``frame_id`` is ``map``. ``max_cells`` caps the
    image's declared size (default :data:`MAX_MAP_CELLS`).
    """
    path = Path(path)
    params = read_map_server_yaml(path)
    if not params.image.exists():
        raise MapLoadError(
            f"{path}: image file {params.image} not found "
            "(a relative 'image' is relative to the YAML's folder)")
    try:
        image = read_image(params.image, max_cells=max_cells)
    except MapLoadError as exc:
        raise MapLoadError(f"{path}: bad image: {exc}") from None
    occ = occupancy_from_image(image, params.mode, params.negate,
                               params.occupied_thresh, params.free_thresh)
    width, height = image.width, image.height
    del image
    data = np.ascontiguousarray(occ[::-1])
    del occ
    data.flags.writeable = False  # GridMap takes a read-only array it owns without a copy
    x, y, yaw = params.origin
    try:
        return GridMap(width=width, height=height, resolution=params.resolution,
                       origin_x=x, origin_y=y, origin_yaw=yaw, data=data, frame_id="map")
    except ValueError as exc:
        raise MapLoadError(f"{path}: {exc}") from None


def _yaml_float(value: float) -> str:
    """Shortest exact float text that YAML 1.1 (PyYAML) also reads as a float."""
    text = repr(float(value))
    if "e" in text and "." not in text.split("e")[0]:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}.0e{exponent}"
    return text


def save_map_server_yaml(grid: GridMap, yaml_path: str | Path,
                         image_name: str | None = None) -> Path:
    """Write ``grid`` as a map_server map: a trinary YAML and a binary PGM.

    Pixels follow nav2's map_saver (trinary, thresholds 0.65 / 0.196): -1 (or
    outside 0..100) -> 205 (unknown), 0..20 -> 254 (free), 65..100 -> 0
    (occupied), 21..64 -> 205. So ``load_map_server_yaml`` returns the same
    grid for values in {-1, 0, 100}. Resolution and origin are written with
    full float precision (nav2's saver rounds them to 3 digits).

    Args:
        grid: the map; ``data`` row 0 at the origin (written as the last
            image row).
        yaml_path: the YAML file to write; its folder must exist.
        image_name: file name of the PGM next to the YAML; default
            ``<yaml stem>.pgm``.

    Returns:
        The path of the written image.
    """
    yaml_path = Path(yaml_path)
    if image_name is None:
        image_name = yaml_path.stem + ".pgm"
    image_path = yaml_path.parent / image_name
    data = np.asarray(grid.data).reshape(grid.height, grid.width)
    occupied_thresh, free_thresh = 0.65, 0.196
    free_max = int(np.rint(free_thresh * 100.0))       # 20, as nav2's saver
    occupied_min = int(np.rint(occupied_thresh * 100.0))  # 65
    pixels = np.full(data.shape, _PGM_UNKNOWN, dtype=np.uint8)
    known = (data >= 0) & (data <= 100)
    pixels[known & (data <= free_max)] = _PGM_FREE
    pixels[known & (data >= occupied_min)] = _PGM_OCCUPIED
    header = f"P5\n# biastar_ms_ros map_io\n{grid.width} {grid.height}\n255\n".encode("ascii")
    image_path.write_bytes(header + np.ascontiguousarray(pixels[::-1]).tobytes())

    lines = [
        f"image: {image_name}",
        "mode: trinary",
        f"resolution: {_yaml_float(grid.resolution)}",
        f"origin: [{_yaml_float(grid.origin_x)}, {_yaml_float(grid.origin_y)}, "
        f"{_yaml_float(grid.origin_yaw)}]",
        "negate: 0",
        f"occupied_thresh: {occupied_thresh}",
        f"free_thresh: {free_thresh}",
    ]
    yaml_path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return image_path


# =============================================================================
# Moving AI
# =============================================================================
@dataclass
class Scenario:
    """One line of a Moving AI ``.scen`` file (cells: x = column, y = row).

    Attributes:
        bucket: difficulty bucket.
        map: map path as written in the file (not resolved).
        width, height: map size in cells.
        start_x, start_y, goal_x, goal_y: start and goal cells.
        optimal: optimal 8-connected path length without corner cutting, cells.
    """

    bucket: int
    map: str
    width: int
    height: int
    start_x: int
    start_y: int
    goal_x: int
    goal_y: int
    optimal: float

    @property
    def start_cell(self) -> tuple[int, int]:
        """Start as a grid cell ``(row, col)`` = ``(start_y, start_x)``."""
        return (self.start_y, self.start_x)

    @property
    def goal_cell(self) -> tuple[int, int]:
        """Goal as a grid cell ``(row, col)`` = ``(goal_y, goal_x)``."""
        return (self.goal_y, self.goal_x)


def _read_text(path: Path, what: str, max_bytes: int) -> str:
    try:
        return _read_regular(path, what, max_bytes).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MapLoadError(f"{path}: cannot read {what} file ({exc})") from None


_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f]")


def _text_lines(path: Path, text: str) -> list[str]:
    """Lines split on ``\\n`` or ``\\r\\n`` only (``str.splitlines`` also splits on
    0x1c-0x1e, 0x85, ...). A control byte other than tab raises :class:`MapLoadError`."""
    lines = text.split("\n")
    for number, line in enumerate(lines, start=1):
        if line.endswith("\r"):
            line = lines[number - 1] = line[:-1]
        bad = _CONTROL.search(line)
        if bad:
            raise MapLoadError(f"{path}: line {number}: control byte "
                               f"0x{ord(bad.group()):02x} at column {bad.start() + 1}")
    if lines and lines[-1] == "":
        lines.pop()  # the text ended with a newline
    return lines


def load_movingai_map(path: str | Path, max_cells: int | None = None) -> GridMap:
    """Load a Moving AI ``.map`` grid benchmark into a :class:`GridMap`.

    Header lines ``type octile``, ``height H``, ``width W`` (either order),
    then ``map`` and H rows of W characters. ``.`` and ``G`` -> 0 (free);
    ``@ O T S W`` -> 100. Row 0 is the first grid line (``y == row``,
    ``x == column``); resolution 1.0, origin ``(0, 0, 0)``. CRLF line endings
    and a missing final newline are accepted; blank lines after the grid are
    ignored. Lines end at ``\\n`` / ``\\r\\n`` only; other control bytes are an error.
    ``max_cells`` caps the declared size (default :data:`MAX_MAP_CELLS`).
    """
    path = Path(path)
    cap = MAX_MAP_CELLS if max_cells is None else int(max_cells)
    lines = _text_lines(path, _read_text(path, "Moving AI map", 2 * cap + (1 << 20)))
    header: dict[str, str] = {}
    i = 0
    while True:
        if i >= len(lines):
            raise MapLoadError(f"{path}: no 'map' line ending the header")
        line = lines[i].strip()
        i += 1
        if not line:
            continue
        if line.lower() == "map":
            break
        parts = line.split()
        if len(parts) != 2:
            raise MapLoadError(f"{path}: line {i}: bad header line {line[:40]!r}")
        header[parts[0].lower()] = parts[1]
    if header.get("type", "octile") != "octile":
        raise MapLoadError(f"{path}: unsupported map type {header['type']!r} (expected octile)")
    size = {}
    for key in ("height", "width"):
        if key not in header:
            raise MapLoadError(f"{path}: header has no '{key}' line")
        try:
            size[key] = int(header[key])
        except ValueError:
            raise MapLoadError(f"{path}: bad {key} {header[key]!r}") from None
        if size[key] <= 0:
            raise MapLoadError(f"{path}: {key} must be positive, got {size[key]}")
    height, width = size["height"], size["width"]
    _check_cells(str(path), width, height, max_cells)

    rows = lines[i:]
    while rows and not rows[-1].strip():
        rows.pop()
    if len(rows) != height:
        raise MapLoadError(f"{path}: header says height {height} but the grid has "
                           f"{len(rows)} rows")
    data = np.empty((height, width), dtype=np.int8)
    for r, row in enumerate(rows):
        if len(row) != width:
            raise MapLoadError(f"{path}: line {i + r + 1} (grid row {r}) has {len(row)} "
                               f"characters, header says width {width}")
        chars = set(row)
        unknown = chars - _MOVINGAI_PASSABLE - _MOVINGAI_BLOCKED
        if unknown:
            raise MapLoadError(f"{path}: line {i + r + 1} (grid row {r}) has unknown "
                               f"terrain character(s) {''.join(sorted(unknown))!r}")
        codes = np.frombuffer(row.encode("ascii"), dtype=np.uint8)
        data[r] = np.where(np.isin(codes, np.frombuffer(b".G", np.uint8)), 0, 100)
    return GridMap(width=width, height=height, resolution=1.0, origin_x=0.0,
                   origin_y=0.0, origin_yaw=0.0, data=data, frame_id="map")


def load_movingai_scen(path: str | Path) -> list[Scenario]:
    """Load a Moving AI ``.scen`` file (``version 1`` or ``version 1.0``).

    Each non-blank line after the version line has 9 fields: bucket, map,
    width, height, start x, start y, goal x, goal y, optimal length. Fields are
    tab-separated (the map name may then contain spaces) or, in AR-style files,
    space-separated. Start and goal must lie inside the stated map size.
    """
    path = Path(path)
    lines = _text_lines(path, _read_text(path, "Moving AI scenario", 1 << 30))
    if not lines or not re.fullmatch(r"version\s+1(\.0+)?", lines[0].strip()):
        first = lines[0].strip()[:40] if lines else ""
        raise MapLoadError(f"{path}: line 1: expected 'version 1' or 'version 1.0', "
                           f"got {first!r}")
    scenarios: list[Scenario] = []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = ([f.strip() for f in line.strip().split("\t")] if "\t" in line
                  else line.split())
        if len(fields) != 9:
            raise MapLoadError(f"{path}: line {number}: expected 9 fields, got {len(fields)}")
        try:
            ints = [int(f) for f in (fields[0], *fields[2:8])]
            optimal = float(fields[8])
        except ValueError:
            raise MapLoadError(f"{path}: line {number}: non-numeric field in "
                               f"{line.strip()[:60]!r}") from None
        bucket, width, height, sx, sy, gx, gy = ints
        if not math.isfinite(optimal) or optimal < 0:
            raise MapLoadError(f"{path}: line {number}: bad optimal length {fields[8]!r}")
        if width <= 0 or height <= 0:
            raise MapLoadError(f"{path}: line {number}: bad map size {width} x {height}")
        for what, x, y in (("start", sx, sy), ("goal", gx, gy)):
            if not (0 <= x < width and 0 <= y < height):
                raise MapLoadError(f"{path}: line {number}: {what} ({x}, {y}) outside "
                                   f"the {width} x {height} map")
        scenarios.append(Scenario(bucket, fields[1], width, height, sx, sy, gx, gy, optimal))
    return scenarios


# =============================================================================
def load_map(path: str | Path, max_cells: int | None = None) -> GridMap:
    """Load a map by extension: ``.yaml``/``.yml`` (map_server) or ``.map`` (Moving AI).

    ``max_cells`` caps the declared map size (default :data:`MAX_MAP_CELLS`)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return load_map_server_yaml(path, max_cells=max_cells)
    if suffix == ".map":
        return load_movingai_map(path, max_cells=max_cells)
    raise MapLoadError(f"{path}: unknown map file type {suffix!r} "
                       "(expected .yaml/.yml map_server or .map Moving AI)")
