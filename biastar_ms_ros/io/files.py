"""Safe reading of map files: size caps, regular files only, one error type.

Every problem with an input file raises :class:`MapLoadError` (a ``ValueError``) whose
message names the file and says what is wrong. A declared map size is checked against
:data:`MAX_MAP_CELLS` (or the caller's ``max_cells``) before anything is decoded or
allocated.
"""
from __future__ import annotations

import stat
from pathlib import Path

#: Largest map a loader decodes by default (width x height, cells): 10^8 = 10000 x 10000.
#: The size an image or ``.map`` declares is checked against it before anything is decoded or
#: allocated (a 252 KB PNG can declare 15000 x 15000 pixels). Every loader takes
#: ``max_cells`` to raise it (the CLI's ``--max-map-cells``).
MAX_MAP_CELLS = 10 ** 8


class MapLoadError(ValueError):
    """A map, image or scenario file is missing, malformed or inconsistent."""


def check_cells(name: str, width: int, height: int, max_cells: int | None) -> None:
    """Raise :class:`MapLoadError` when a declared size exceeds ``max_cells``."""
    cap = MAX_MAP_CELLS if max_cells is None else int(max_cells)
    if width * height > cap:
        raise MapLoadError(
            f"{name}: declares {width} x {height} = {width * height} cells, more than the "
            f"maximum {cap} (raise it with max_cells / --max-map-cells if this map is real)")


def regular_file_size(path: Path, what: str) -> int:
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


def read_regular(path: Path, what: str, max_bytes: int) -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (else :class:`MapLoadError`)."""
    size = regular_file_size(path, what)
    if size > max_bytes:
        raise MapLoadError(f"{path}: {what} file has {size} bytes, more than the {max_bytes} "
                           "a map of the maximum size can take")
    try:
        with open(path, "rb") as f:
            return f.read(max_bytes + 1)
    except OSError as exc:
        raise MapLoadError(f"{path}: cannot read {what} file ({exc})") from None


def max_file_bytes(max_cells: int | None) -> int:
    """Largest map file worth reading for a cap of ``max_cells`` cells: a plain-text PGM
    takes up to 6 bytes a sample, an RGBA image 8, plus headers."""
    return 8 * (MAX_MAP_CELLS if max_cells is None else int(max_cells)) + (1 << 20)


__all__ = ["MAX_MAP_CELLS", "MapLoadError", "check_cells", "max_file_bytes", "read_regular",
           "regular_file_size"]
