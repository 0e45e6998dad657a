"""Image decoders for map files: PGM/PPM (``P2``/``P5``/``P3``/``P6``, 8 or 16 bit) and PNG
(zlib + numpy), so loading a map never needs Pillow or any other imaging library.

Safe on hostile input: the declared size is checked against ``max_cells`` (default
:data:`~.files.MAX_MAP_CELLS`) from the header, before any decoding, and compressed data is
inflated only up to the declared size. Every problem raises :class:`~.files.MapLoadError`.
Row 0 of a decoded image is the top of the picture.
"""
from __future__ import annotations

import re
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .files import MapLoadError, check_cells, max_file_bytes, read_regular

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


def read_image(path: str | Path, max_cells: int | None = None) -> Image:
    """Read a PGM/PPM or PNG image, recognised by its first bytes (not its name).

    ``max_cells`` caps the declared width x height (default :data:`MAX_MAP_CELLS`).
    """
    path = Path(path)
    raw = read_regular(path, "image", max_file_bytes(max_cells))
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
    check_cells(name, width, height, max_cells)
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
    check_cells(name, width, height, max_cells)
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


__all__ = ["Image", "read_image", "read_png", "read_pnm"]
