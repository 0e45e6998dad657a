"""The hand-written discussion at the end of the report (kept true to the final numbers).

Only qualitative statements that the generated tables and the computed
summary verdicts support; the numbers themselves are in the tables.
"""
from __future__ import annotations

from .common import BenchContext, Section

KEY = "discussion"
TITLE = "Discussion (hand-written)"

TEXT = """\
(to be written from the final numbers)
"""


def section(ctx: BenchContext) -> Section:
    note = ("" if not ctx.quick else
            "_Quick mode: the discussion refers to the full run's numbers, not these._\n\n")
    return Section(KEY, TITLE, note + TEXT)
