"""The report's summary: the paper's claims next to what this run measured.

Every verdict here is computed from the numbers of the run (``ctx.data`` of the
paper and Moving AI sections), so it stays true when the code changes; the
hand-written discussion (:mod:`.discussion`) only says things these verdicts
and tables support.
"""
from __future__ import annotations

from .common import BenchContext, Section, md_table
from .scenarios import overall

KEY = "summary"
TITLE = "Summary: the paper's claims vs this run"


def _count(pred, items) -> tuple[int, int]:
    items = list(items)
    return sum(1 for x in items if pred(x)), len(items)


def _verdict(k: int, n: int) -> str:
    if n == 0:
        return "not measured"
    if k == n:
        return "agrees"
    if k == 0:
        return "**disagrees**"
    return f"**partly** ({k}/{n})"


def claims(ctx: BenchContext) -> list[list[str]]:
    """Rows ``[claim (paper), measured, verdict]``."""
    rows: list[list[str]] = []
    paper = ctx.data.get("paper")
    if paper is not None:
        recs, sizes = paper["records"], paper["sizes"]
        smoothing = paper["smoothing"]
        maps = [f"{s}x{s}" for s in sizes]

        def per_map(fn) -> str:
            return ", ".join(f"{m}: {fn(s)}" for m, s in zip(maps, sizes))

        def ratio(key: str, a: str = "optimized", b: str = "astar", digits: int = 2):
            return lambda s: f"{recs[(s, a)][key] / recs[(s, b)][key]:.{digits}f}"

        k, n = _count(lambda s: recs[(s, "optimized")]["expanded"] < recs[(s, "astar")]["expanded"]
                      and recs[(s, "optimized")]["expanded"]
                      < recs[(s, "bidirectional")]["expanded"], sizes)
        rows.append(["Optimized BiA* expands fewer nodes than A* and bidirectional A* (Fig. 4)",
                     "expanded optimized / A*: " + per_map(ratio("expanded")),
                     _verdict(k, n)])
        k, n = _count(lambda s: recs[(s, "optimized")]["search_ms"]
                      < recs[(s, "astar")]["search_ms"], sizes)
        rows.append(["... and searches faster (Sec. IV.A, V)",
                     "search time optimized / A*: " + per_map(ratio("search_ms")),
                     _verdict(k, n)])
        k, n = _count(lambda s: recs[(s, "optimized")]["raw_turns"]
                      < recs[(s, "astar")]["raw_turns"], sizes)
        rows.append(["Optimized BiA* gives fewer turns than A* (Fig. 4)",
                     "raw turns optimized vs A*: " + per_map(
                         lambda s: f"{recs[(s, 'optimized')]['raw_turns']} vs "
                                   f"{recs[(s, 'astar')]['raw_turns']}"),
                     _verdict(k, n)])
        k, n = _count(lambda s: recs[(s, "optimized")]["raw_length"]
                      <= recs[(s, "astar")]["raw_length"] + 1e-9, sizes)
        rows.append(["Optimized BiA* gives a more concise (not longer) path than A* (Fig. 4)",
                     "raw length optimized / A*: " + per_map(ratio("raw_length", digits=3)),
                     _verdict(k, n)])
        items = [(s, a) for s in sizes for a in ("astar", "bidirectional", "optimized")]
        k, n = _count(lambda sa: recs[sa]["critical_nodes"] < recs[sa]["raw_nodes"]
                      and recs[sa]["critical_length"] <= recs[sa]["raw_length"] + 1e-9, items)
        rows.append(["Critical node retention reduces node count and length of every path "
                     "(Fig. 5, 6)",
                     f"fewer nodes and not longer in {k} of {n} (map, algorithm) cases",
                     _verdict(k, n)])
        k, n = _count(lambda s: recs[(s, "optimized")]["critical_length"]
                      <= recs[(s, "astar")]["critical_length"] + 1e-9, sizes)
        rows.append(["... which fixes the optimized search's path length (Sec. IV.B)",
                     "critical length optimized / A* critical: "
                     + per_map(ratio("critical_length", digits=3)),
                     _verdict(k, n)])
        bez = [smoothing[s][2] for s in sizes]
        raw = [smoothing[s][0] for s in sizes]
        rep = [smoothing[s][1] for s in sizes]
        k, n = _count(lambda r: r["bad"] > 0 and not r.get("failed"), bez)
        rows.append(["Bézier over the same control points hits obstacles / inflation zones "
                     "(Fig. 7)",
                     "Bézier samples in inflation zone: " + per_map(
                         lambda s: f"{smoothing[s][2]['bad']}/{smoothing[s][2]['samples']}"),
                     _verdict(k, n)])
        k, n = _count(lambda r: r["bad"] == 0 and not r.get("failed"), raw)
        rows.append(["Minimum snap avoids obstacles by itself (Fig. 7)",
                     "minimum snap (no repair) samples in inflation zone: " + per_map(
                         lambda s: f"{smoothing[s][0]['bad']}/{smoothing[s][0]['samples']}"),
                     _verdict(k, n)])
        k, n = _count(lambda r: r["bad"] == 0 and "fell back" not in r["note"]
                      and not r.get("failed"), rep)
        rows.append(["(ours) Minimum snap with the collision repair loop is collision free "
                     "without falling back",
                     "repaired samples in inflation zone: " + per_map(
                         lambda s: f"{smoothing[s][1]['bad']} ({smoothing[s][1]['note']})"),
                     _verdict(k, n)])
        k, n = _count(lambda s: smoothing[s][1]["jerk"] < smoothing[s][2]["jerk"], sizes)
        rows.append(["Minimum snap is smoother than Bézier (Fig. 7)",
                     "∫jerk² min snap (repaired) vs Bézier: " + per_map(
                         lambda s: f"{smoothing[s][1]['jerk']:.3g} vs "
                                   f"{smoothing[s][2]['jerk']:.3g}"),
                     _verdict(k, n)])
    mai = ctx.data.get("movingai")
    if mai is not None:
        recs = mai["records"]
        o, a = overall(recs, "optimized"), overall(recs, "astar")
        b = overall(recs, "bidirectional")
        rows.append(["(beyond the paper) Moving AI: optimized BiA* expansions / A*",
                     f"median {o['exp_ratio']:.3f} over {o['ok']} scenarios",
                     "agrees" if o["exp_ratio"] < 1 else "**disagrees**"])
        rows.append(["(beyond the paper) Moving AI: raw path length / optimal",
                     f"A* {a['raw_ratio']:.3f}, bidirectional {b['raw_ratio']:.3f} "
                     f"(max {b['raw_ratio_max']:.3f}), optimized {o['raw_ratio']:.3f} median, "
                     f"p90 {o['raw_ratio_p90']:.3f}, max {o['raw_ratio_max']:.3f}",
                     "A* optimal; optimized is not" if o["raw_ratio_p90"] > 1 + 1e-4 else
                     "all near optimal"])
        rows.append(["(beyond the paper) Moving AI: critical length / optimal",
                     f"optimized {o['critical_ratio']:.3f} vs A* {a['critical_ratio']:.3f} "
                     "(median)", "critical nodes shrink but do not close the gap"
                     if o["critical_ratio"] > a["critical_ratio"] + 1e-3 else "gap closed"])
        rows.append(["(beyond the paper) Moving AI: minimum snap trajectory usable "
                     "(collision free without a fallback; in brackets: with stops at some "
                     "knots)",
                     f"A* {a['smooth_ok']}/{a['ok']} (+{a['smooth_stops']}), optimized "
                     f"{o['smooth_ok']}/{o['ok']} (+{o['smooth_stops']})",
                     "agrees" if o["smooth_ok"] == o["ok"] else "**partly**: radius 0 paths "
                                                                 "hug walls"])
    ros = ctx.data.get("rosmaps")
    if ros is not None:
        recs = ros["records"]
        o, a = overall(recs, "optimized"), overall(recs, "astar")
        rows.append(["(beyond the paper) ROS maps, 0.2 m radius: optimized BiA* vs A*",
                     f"expansions / A* median {o['exp_ratio']:.3f}; raw length / A* median "
                     f"{o['raw_ratio']:.3f}, max {o['raw_ratio_max']:.3f}; minimum snap used "
                     f"A* {a['smooth_ok']}/{a['ok']}, optimized {o['smooth_ok']}/{o['ok']}",
                     "fewer expansions, longer paths" if o["exp_ratio"] < 1
                     and o["raw_ratio_max"] > 1 + 1e-6 else "see table"])
    return rows


def run(ctx: BenchContext) -> list[Section]:
    rows = claims(ctx)
    if not rows:
        return []
    body = ("Verdicts are computed from this run's numbers (see the sections below); bold "
            "marks where the measurement does not support the paper's claim.\n\n"
            + md_table(["claim", "measured", "verdict"], rows, ["l", "l", "l"]))
    return [Section(KEY, TITLE, body)]

