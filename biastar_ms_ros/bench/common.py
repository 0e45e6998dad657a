"""Shared pieces of the benchmark report: context, sections, progress bar, tables, statistics.

A report is a list of :class:`Section` objects, each produced by one module's
``run(ctx) -> list[Section]`` (see :mod:`biastar_ms_ros.bench.__main__`).
:func:`assemble` writes them into one markdown file between
``<!-- section:KEY -->`` / ``<!-- /section:KEY -->`` markers, so a later run of
only some sections (``--only KEY``) replaces those and keeps the others.
No ROS imports; matplotlib only in :mod:`.figures`.
"""
from __future__ import annotations

import datetime as _dt
import math
import os
import platform
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

#: Where the real maps live relative to the repository root (read in place, never copied).
REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SHARED_MAPS = Path(os.environ.get("BIASTAR_SHARED_MAPS",
                                          REPO_ROOT.parent / "shared" / "maps"))

#: Human-readable names of the planner's algorithms (``PlannerConfig.algorithm``).
ALGORITHM_LABELS = {
    "astar": "A*",
    "bidirectional": "bidirectional A*",
    "optimized": "optimized BiA* (paper)",
    "balanced": "balanced (weighted BiA* + landmarks + theta)",
}


@dataclass
class Section:
    """One part of the report.

    Attributes:
        key: stable identifier (letters, digits, ``_``), used in the file's markers.
        title: level-2 heading.
        body: markdown below the heading (tables, text, figure links).
        figures: figure files written for this section (absolute paths).
    """

    key: str
    title: str
    body: str
    figures: list[Path] = field(default_factory=list)

    def markdown(self) -> str:
        return (f"<!-- section:{self.key} -->\n## {self.title}\n\n{self.body.rstrip()}\n"
                f"<!-- /section:{self.key} -->\n")


@dataclass
class BenchContext:
    """Settings and shared data of one benchmark run.

    Attributes:
        out_dir: folder of ``results.md``; figures go to ``out_dir / 'figures'``.
        maps_dir: the shared real maps (``movingai/``, ``ros/``) or None when absent.
        quick: only the smallest cases (the test suite's mode).
        seed: seed of every random choice (start/goal pairs).
        progress: draw progress bars on stderr.
        per_range: Moving AI scenarios per map and optimal-length range.
        ros_pairs: random start/goal pairs per ROS map.
        data: results one section leaves for a later one (e.g. the peers reuse the
            Moving AI pairs and our timings on them).
    """

    out_dir: Path
    maps_dir: Path | None
    quick: bool = False
    seed: int = 0
    progress: bool = True
    per_range: int = 10
    ros_pairs: int = 40
    data: dict[str, Any] = field(default_factory=dict)

    @property
    def figures_dir(self) -> Path:
        return self.out_dir / "figures"

    def figure(self, name: str) -> Path:
        """Path of a figure file (the folder is created)."""
        self.figures_dir.mkdir(parents=True, exist_ok=True)
        return self.figures_dir / name

    def link(self, path: Path, alt: str) -> str:
        """Markdown image link to ``path``, relative to ``out_dir``."""
        rel = os.path.relpath(Path(path), self.out_dir).replace(os.sep, "/")
        return f"![{alt}]({rel})"

    def progress_bar(self, total: int, label: str) -> "Progress":
        return Progress(total, label, enabled=self.progress)


# ------------------------------------------------------------------------------------------
# Progress bar (stderr, no dependency)
# ------------------------------------------------------------------------------------------
class Progress:
    """A small stderr progress bar: ``label [#####.....] 12/40  3s, ~9s left``.

    On a terminal it redraws one line; otherwise (logs, pytest) it prints a line
    at every 25 % so logs stay short.
    """

    def __init__(self, total: int, label: str, enabled: bool = True, stream: Any = None,
                 width: int = 28) -> None:
        self.total = max(int(total), 0)
        self.label = label
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.done = 0
        self.t0 = time.perf_counter()
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._next_quarter = 1
        if self.enabled and not self._tty:
            print(f"{label}: {self.total} steps", file=self.stream, flush=True)

    def update(self, n: int = 1, note: str = "") -> None:
        self.done = min(self.total, self.done + n)
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.t0
        if self._tty:
            frac = self.done / self.total if self.total else 1.0
            fill = int(round(frac * self.width))
            eta = elapsed / self.done * (self.total - self.done) if self.done else 0.0
            line = (f"\r{self.label} [{'#' * fill}{'.' * (self.width - fill)}] "
                    f"{self.done}/{self.total} {elapsed:5.0f}s, ~{eta:4.0f}s left {note[:30]:30s}")
            self.stream.write(line)
            self.stream.flush()
        elif self.total and self.done * 4 >= self._next_quarter * self.total:
            while self.done * 4 >= self._next_quarter * self.total and self._next_quarter <= 4:
                self._next_quarter += 1
            print(f"{self.label}: {self.done}/{self.total} ({elapsed:.0f} s)", file=self.stream,
                  flush=True)

    def close(self) -> None:
        if self.enabled and self._tty:
            elapsed = time.perf_counter() - self.t0
            self.stream.write(f"\r{self.label} [{'#' * self.width}] {self.done}/{self.total} "
                              f"{elapsed:5.0f}s{' ' * 42}\n")
            self.stream.flush()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ------------------------------------------------------------------------------------------
# Statistics and formatting
# ------------------------------------------------------------------------------------------
def median(values: Iterable[float]) -> float:
    """Median of the finite values (NaN when there are none)."""
    v = np.array([float(x) for x in values], dtype=float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else math.nan


def quantile(values: Iterable[float], q: float) -> float:
    """``q``-quantile (0..1) of the finite values (NaN when there are none)."""
    v = np.array([float(x) for x in values], dtype=float)
    v = v[np.isfinite(v)]
    return float(np.quantile(v, q)) if v.size else math.nan


def fmt(value: Any, digits: int = 3) -> str:
    """A table cell: ints as is, floats with ``digits`` decimals, NaN as an en dash."""
    if value is None:
        return "–"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        if not math.isfinite(float(value)):
            return "–" if math.isnan(float(value)) else ("inf" if value > 0 else "-inf")
        return f"{float(value):.{digits}f}"
    return str(value)


def md_table(headers: Sequence[str], rows: Sequence[Sequence[Any]],
             align: Sequence[str] | None = None) -> str:
    """A markdown table; cells go through :func:`fmt` unless they are strings already."""
    align = align or ["l"] + ["r"] * (len(headers) - 1)
    if len(align) != len(headers) or any(len(r) != len(headers) for r in rows):
        raise ValueError(f"markdown table: {len(headers)} headers, {len(align)} alignments, "
                         f"rows of {sorted({len(r) for r in rows})} cells")
    marks = {"l": "---", "r": "---:", "c": ":---:"}
    out = ["| " + " | ".join(headers) + " |",
           "|" + "|".join(marks[a] for a in align) + "|"]
    for row in rows:
        out.append("| " + " | ".join(c if isinstance(c, str) else fmt(c) for c in row) + " |")
    return "\n".join(out) + "\n"


def pct(part: int, whole: int) -> str:
    """``'part/whole (xx %)'``."""
    return f"{part}/{whole} ({100.0 * part / whole:.0f} %)" if whole else "0/0"


def length_range_label(lo: float, hi: float, unit: str = "") -> str:
    """``'[16, 32)'`` style label of a half-open range (``hi`` may be inf)."""
    u = f" {unit}" if unit else ""
    lo_s = f"{lo:g}"
    return f"≥ {lo_s}{u}" if math.isinf(hi) else f"[{lo_s}, {hi:g}){u}"


# ------------------------------------------------------------------------------------------
# Machine description
# ------------------------------------------------------------------------------------------
def cpu_model() -> str:
    """CPU model from /proc/cpuinfo (or platform.processor())."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(module: str) -> str:
    try:
        mod = __import__(module)
        return str(getattr(mod, "__version__", "installed"))
    except Exception:  # noqa: BLE001 - any import problem means "not available"
        return "not installed"


def git_revision() -> str:
    """Short commit of the repository (with ``+local changes`` when the tree is dirty)."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT,
                             capture_output=True, text=True, timeout=5)
        if rev.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=REPO_ROOT, capture_output=True, text=True, timeout=5)
        return rev.stdout.strip() + (" + local changes" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine_info() -> dict[str, str]:
    """Platform, CPU, core count, Python and library versions, date (UTC), revision."""
    return {
        "date (UTC)": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M"),
        "platform": platform.platform(),
        "CPU": f"{cpu_model()} ({os.cpu_count()} logical cores)",
        "Python": platform.python_version(),
        "numpy": _version("numpy"),
        "scipy": _version("scipy"),
        "osqp": _version("osqp"),
        "matplotlib": _version("matplotlib"),
        "revision": git_revision(),
    }


# ------------------------------------------------------------------------------------------
# Report assembly
# ------------------------------------------------------------------------------------------
_SECTION_RE = re.compile(r"<!-- section:(\w+) -->\n.*?<!-- /section:\1 -->\n", re.S)


def existing_sections(path: Path) -> dict[str, str]:
    """Sections (key -> markdown including markers) of an existing report file."""
    if not path.is_file():
        return {}
    text = path.read_text(encoding="utf-8")
    return {m.group(1): m.group(0) for m in _SECTION_RE.finditer(text)}


_HEADER_RE = re.compile(r"<!-- header -->\n(.*?)<!-- /header -->\n", re.S)
_RERUN_RE = re.compile(r"^Partly re-run: .*\n", re.M)


def assemble(path: Path, header: str, sections: Sequence[Section], order: Sequence[str],
             keep_others: bool = False, rerun_note: str = "") -> Path:
    """Write the report: ``header``, a table of contents, then the sections in ``order``
    (keys not in ``order`` last).

    With ``keep_others`` (a partial re-run), the sections of the existing file that were
    not re-run are kept as they were, and so is its header (machine, date and run time
    of the full run), with ``rerun_note`` added as a ``Partly re-run: ...`` line.
    """
    fresh = {s.key: s.markdown() for s in sections}
    titles = {s.key: s.title for s in sections}
    merged: dict[str, str] = {}
    if keep_others:
        for key, text in existing_sections(path).items():
            merged[key] = text
            m = re.search(r"^## (.+)$", text, re.M)
            titles.setdefault(key, m.group(1) if m else key)
        old = _HEADER_RE.search(path.read_text(encoding="utf-8")) if path.is_file() else None
        if old is not None:
            header = _RERUN_RE.sub("", old.group(1)).rstrip() + "\n\n" \
                + (f"Partly re-run: {rerun_note}\n" if rerun_note else "")
    merged.update(fresh)
    keys = [k for k in order if k in merged] + [k for k in merged if k not in order]
    toc = "\n".join(f"- [{titles[k]}](#{_anchor(titles[k])})" for k in keys)
    text = ("<!-- header -->\n" + header.rstrip() + "\n<!-- /header -->\n\n" + toc + "\n\n"
            + "\n".join(merged[k] for k in keys))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def _anchor(title: str) -> str:
    """GitHub's heading anchor: lower case, spaces to '-', punctuation dropped."""
    a = title.strip().lower()
    a = re.sub(r"[^\w\- ]", "", a)
    return a.replace(" ", "-")
