"""ROS map_server maps: the YAML metadata + image loader (nav2_map_server's semantics) and
the saver, plus a costmap writer in ``mode: raw``.

Grid convention (see :mod:`biastar_ms_ros.planning.grid`): the returned ``GridMap.data`` is
int8 ``(height, width)`` with row 0 at the map origin. Image row 0 is the TOP of the picture,
i.e. the highest ``y``, so ``grid row = height - 1 - image row`` (exactly like
``nav2_map_server`` filling ``OccupancyGrid.data``). Every problem with an input file raises
:class:`~.files.MapLoadError` naming the file.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from biastar_ms_ros.planning.grid import (MAX_ABS_ORIGIN_M, MAX_RESOLUTION_M, MIN_RESOLUTION_M,
                                          GridMap)

from .files import MapLoadError, read_regular
from .images import Image, read_image

#: map_server modes (``mode:`` key); ``trinary`` when the key is absent.
MAP_MODES = ("trinary", "scale", "raw")

#: GraphicsMagick as shipped with Ubuntu (what nav2 links) is built with 16-bit
#: quantums; nav2 computes ``shade = mean(quantums) / MaxRGB`` in that scale.
_QUANTUM_MAX = 65535.0

#: Pixel values nav2's map_saver writes in trinary mode.
_PGM_FREE, _PGM_OCCUPIED, _PGM_UNKNOWN = 254, 0, 205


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
        text = read_regular(path, "map YAML", 1 << 20).decode("utf-8")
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


def save_costmap_yaml(costmap: GridMap, yaml_path: str | Path) -> Path:
    """Write a costmap as a map_server map in ``mode: raw`` (pixel = value, 255 = unknown),
    which :func:`load_map_server_yaml` (and nav2_map_server) read back exactly.
    Returns the path of the PGM written next to the YAML."""
    yaml_path = Path(yaml_path)
    image_path = yaml_path.with_suffix(".pgm")
    data = np.asarray(costmap.data).reshape(costmap.height, costmap.width)
    pixels = np.where(data < 0, 255, data).astype(np.uint8)
    header = (f"P5\n# biastar_ms_ros costmap\n{costmap.width} {costmap.height}\n255\n"
              .encode("ascii"))
    image_path.write_bytes(header + np.ascontiguousarray(pixels[::-1]).tobytes())
    yaml_path.write_text("\n".join([
        f"image: {image_path.name}", "mode: raw", f"resolution: {costmap.resolution!r}",
        f"origin: [{costmap.origin_x!r}, {costmap.origin_y!r}, {costmap.origin_yaw!r}]",
        "negate: 0", "occupied_thresh: 0.65", "free_thresh: 0.196"]) + "\n", encoding="utf-8")
    return image_path


__all__ = ["MAP_MODES", "MapServerParams", "load_map_server_yaml", "occupancy_from_image",
           "read_map_server_yaml", "save_costmap_yaml", "save_map_server_yaml"]
