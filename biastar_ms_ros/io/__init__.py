"""Map files in and out: map_server YAML + PGM/PNG, Moving AI ``.map`` / ``.scen``, and the
bundled paper-style maps. Plain Python over numpy (plus PyYAML for the map_server metadata);
no ROS imports. The planning core (:mod:`biastar_ms_ros.planning`) reads no files: these
loaders turn files into :class:`~biastar_ms_ros.planning.grid.GridMap` values.

* :mod:`.files` -- :class:`MapLoadError`, :data:`MAX_MAP_CELLS`, safe reading.
* :mod:`.images` -- PGM/PPM and PNG decoders.
* :mod:`.map_server` -- map_server YAML + image, and the saver.
* :mod:`.movingai` -- Moving AI maps and scenarios.
* :mod:`.paper_maps` -- seeded paper-style maps and the bundled demo map.

:func:`load_map` picks the loader by the file's extension. Every problem with an input file
raises :class:`MapLoadError` (a ``ValueError``) whose message names the file and says what
is wrong.
"""
from __future__ import annotations

from pathlib import Path

from biastar_ms_ros.planning.grid import GridMap

from .files import MAX_MAP_CELLS, MapLoadError
from .images import Image, read_image, read_png, read_pnm
from .map_server import (MAP_MODES, MapServerParams, load_map_server_yaml, occupancy_from_image,
                         read_map_server_yaml, save_map_server_yaml)
from .movingai import Scenario, load_movingai_map, load_movingai_scen

__all__ = [
    "Image",
    "MAP_MODES",
    "MAX_MAP_CELLS",
    "MapLoadError",
    "MapServerParams",
    "Scenario",
    "load_map",
    "load_map_server_yaml",
    "load_movingai_map",
    "load_movingai_scen",
    "occupancy_from_image",
    "read_image",
    "read_map_server_yaml",
    "read_png",
    "read_pnm",
    "save_map_server_yaml",
]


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
