"""The hand-written discussion at the end of the report (kept true to the final numbers).

Only qualitative statements that the generated tables and the computed
summary verdicts support; the numbers themselves are in the tables.
"""
from __future__ import annotations

from .common import BenchContext, Section

KEY = "discussion"
TITLE = "Discussion (hand-written)"

TEXT = """\
**Search.** The paper's weighting f = g + e^h * h (eq. 9-10, h in cells) is, in effect, a
greedy best-first search: e^h is already about 150 at h = 5 cells, so beyond a few cells
from the target the cost so far g no longer influences the order of expansion. That
explains both halves of the Fig. 4 rows. The paper is right that the optimized BiA*
expands far fewer nodes than A* and bidirectional A* and searches faster: on every paper
map, and overall on the Moving AI and ROS maps (least in the maze, where there is only one
corridor to follow). But its raw paths are longer than A*'s
optimal ones on the larger maps and have more turns, not fewer: the paper's claim of "a
more concise path" with fewer turns does not hold here. The Moving AI tables show the
same pattern: the median detour is modest, the tail (p90, maximum) is large. Aiming at
the opposite search's *current* node (eq. 5 and 7) makes the target move, which adds
zig-zags (see the Fig. 4 and ROS figures). Plain bidirectional A* with the paper's stop
rule (stop at the first node closed by both searches) is not guaranteed optimal; in
this run it was optimal on most queries, with occasional small detours (the `max`
columns), and on the two largest paper maps it saves few expansions over A*.

**Critical nodes.** Retention always removed most nodes and never lengthened a path, as
the paper says (Fig. 5, 6). It cannot undo the greedy search's detours, though: after
retention the optimized BiA* path is still longer than A*'s critical path on most paper
maps, and on the Moving AI maps its median critical length is about the optimal grid
length, while A*'s critical path is shorter than that (segments between critical nodes
are any-angle). So retention narrows the gap the paper says it fixes, but does not
close it.

**Smoothing (Fig. 7).** With the quarter points and midpoints as control points, the
global Bézier curve (degree = number of control points - 1) passes through only the
first and last point and cuts corners: many of its samples lie in the inflation zone and,
on most maps, inside obstacles, as the paper reports. It is, however, smoother than
minimum snap by every measure here (integrated squared jerk and snap, maximum
curvature): a high-degree global Bézier curve is close to an average of its control
polygon. So "minimum snap is smoother" is not what we measure; minimum snap's advantage
is that it interpolates the control points, which is what keeps it out of the
obstacles. Nothing in the minimum snap QP keeps the curve *between* the points out of
obstacles, though; the `no repair` rows show what the QP alone gives on these maps (the
summary counts where it stayed clear). The planner therefore checks the curve and inserts
midpoints where it collides (Richter, Bry & Roy); if that runs out, it stops only at the
segments that still collide (rest-to-rest minimum snap between the stops, still C3), and
only if that would take more than half of the knots does it fall back to stop-and-turn.
Its check uses curve samples about half a cell apart, so the table counts the
denser trajectory samples independently and flags any repaired row where the two
disagree. The `minimum_snap` and planner rows are built on different knots (column
`curve knots`: both split long segments, with different piece lengths), so they differ
even where the repair loop inserted nothing.

**Beyond the paper.** The Moving AI optima are for the bare grid, so those plans use radius
0: paths touch obstacle corners, and on long queries, above all in the maze with its
one-cell corridors, minimum snap often cannot be repaired within its budget; the planner
then stops at the segments that still collide (the `with stops` column; those trajectories
took 1.2-2.2 x the stop-and-turn timing in a trial on random512, which itself stops at
every vertex and turns in place in no time) or, in the maze, mostly falls back to
stop-and-turn (the rest of the `min snap used` column). With a
real protection radius (the ROS maps, 0.2 m) smoothing worked on every query of this run.
The `corridor` smoother (not the paper's; section Smoothers) is smooth on every one of those
plans, the long maze queries included, without any fallback: its Bezier pieces stay in boxes
of free cells, and its time law is the curve's time-optimal traversal.
The peers use exactly our movement rule (checked on small grids that tell the rules
apart) and return the same lengths as our A* on every pair, which cross-checks our A*.
With the search loops compiled (numba), our A* is as fast as nano-astar (C++) on the maze,
where both expand every corridor, and 1.3-4 x slower elsewhere (section Speed: mostly the
Euclidean heuristic, which expands more than nano-astar's octile one, and a fixed cost per
call of a few tens of microseconds that dominates the smallest maps); the paper's optimized
BiA* beats nano-astar's optimal A* on 4 of the 6 Moving AI maps (medians of the long
queries; not on arena and lak303d) because it expands a fraction of the nodes. The whole default pipeline (search, critical nodes and the paper's minimum snap, whose equality-constrained QP is solved exactly by the banded elimination) takes about as long as nano-astar's A* alone on the ROS maps at 5 cm and less on the larger grids (section Speed, `total / nano-astar`). python-pathfinding (pure Python, resets every node per query) is
several times slower.

**Caveats.** Timings come from a shared two-core machine while other jobs ran; compare
ratios, not milliseconds, and not with the paper's MATLAB times. The paper's maps are not
published; ours are seeded look-alikes, so only the qualitative comparisons transfer.
The `balanced` preset (weighted BiA* with landmarks and theta: weight 1.5 instead of e^h, a landmark heuristic over 4
landmarks computed once per map, and the any-angle `theta` critical node pass) is chosen by
the trade-off study below; it is not the paper's method, which stays the default.
"""


def section(ctx: BenchContext) -> Section:
    note = ("" if not ctx.quick else
            "_Quick mode: the discussion refers to the full run's numbers, not these._\n\n")
    return Section(KEY, TITLE, note + TEXT)
