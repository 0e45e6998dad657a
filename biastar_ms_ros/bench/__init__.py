"""Benchmark and report of BiA*-MS: the paper's experiment (Sec. IV) and beyond.

Run ``python -m biastar_ms_ros.bench`` (console script ``biastar-bench``); it
writes ``docs/results.md`` and ``docs/figures/*.png``. See
:mod:`biastar_ms_ros.bench.__main__` for the options and for how another
module adds a section to the report. No ROS imports.
"""
from __future__ import annotations

from .common import BenchContext, Section

__all__ = ["BenchContext", "Section"]
