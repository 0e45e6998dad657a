"""Moving AI benchmark maps (``.map``) and scenarios (``.scen``).

Resolution 1 cell = 1 unit, origin ``(0, 0, 0)``; row 0 is the first text line, ``x`` is the
column and ``y`` the row, so cell ``(row=y, col=x)`` has its centre at world
``(x + 0.5, y + 0.5)``. Lines end at ``\n`` or ``\r\n`` only; every problem raises
:class:`~.files.MapLoadError` naming the file and line.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from biastar_ms_ros.planning.grid import GridMap

from .files import MAX_MAP_CELLS, MapLoadError, check_cells, read_regular

_MOVINGAI_PASSABLE = frozenset(".G")
_MOVINGAI_BLOCKED = frozenset("@OTSW")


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
        return read_regular(path, what, max_bytes).decode("utf-8")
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
    check_cells(str(path), width, height, max_cells)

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


__all__ = ["Scenario", "load_movingai_map", "load_movingai_scen"]
