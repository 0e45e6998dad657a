"""The benchmark report (`python -m biastar_ms_ros.bench`): structure and internal consistency.

The quick run is executed once per test session (module fixture); the tests check the
report's sections, tables and figures and that the numbers agree with each other (never
their values: speed and path quality are what the report measures, not what tests assert).
"""
from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from biastar_ms_ros.bench import common, movingai, peers
from biastar_ms_ros.bench.__main__ import REPORT_ORDER, main, run_bench, write_paper_maps
from biastar_ms_ros.io import Scenario, load_map_server_yaml
from biastar_ms_ros.io.paper_maps import DATA_MAPS_DIR, PAPER_SIZES, paper_scenario

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick(tmp_path_factory, shared_maps):
    out = tmp_path_factory.mktemp("bench")
    ctx, report = run_bench(["--quick", "--out", str(out), "--maps", str(shared_maps),
                             "--no-progress"])
    return ctx, report, report.read_text(encoding="utf-8")


def sections_of(text: str) -> dict[str, str]:
    return {m.group(1): m.group(2) for m in
            re.finditer(r"<!-- section:(\w+) -->\n(.*?)<!-- /section:\1 -->", text, re.S)}


def tables_of(text: str) -> list[tuple[list[str], list[list[str]]]]:
    """Markdown tables of ``text``: (headers, rows of cells)."""
    out = []
    lines = text.splitlines()
    i = 0
    while i < len(lines) - 1:
        if lines[i].startswith("|") and re.fullmatch(r"\|(:?-+:?\|)+", lines[i + 1]):
            headers = [c.strip() for c in lines[i].strip("|").split("|")]
            rows = []
            i += 2
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip("|").split("|")])
                i += 1
            out.append((headers, rows))
        else:
            i += 1
    return out


def table_with(text: str, *columns: str) -> list[dict[str, str]]:
    """Rows (as dicts) of every table in ``text`` that has all ``columns``."""
    rows = []
    for headers, body in tables_of(text):
        if all(c in headers for c in columns):
            rows += [dict(zip(headers, r)) for r in body]
    assert rows, f"no table with columns {columns}"
    return rows


def num(cell: str) -> float:
    return math.nan if cell in ("–", "") else float(cell)


def fraction(cell: str) -> tuple[int, int]:
    m = re.match(r"(\d+)/(\d+)", cell)
    assert m, cell
    return int(m.group(1)), int(m.group(2))


# ------------------------------------------------------------------------------------------
def test_report_has_every_section_table_and_figure(quick):
    ctx, report, text = quick
    secs = sections_of(text)
    assert set(secs) >= {"summary", "paper", "movingai", "rosmaps", "peers", "discussion"}
    keys = [k for k in re.findall(r"<!-- section:(\w+) -->", text)]
    assert keys == [k for k in REPORT_ORDER if k in keys]  # report order
    for key in ("summary", "paper", "movingai", "rosmaps", "peers"):
        assert tables_of(secs[key]), key
    # Machine and date in the header.
    head = text.split("<!-- section:")[0]
    for field in ("date (UTC)", "platform", "CPU", "Python", "numpy", "run time"):
        assert f"| {field} |" in head
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(links) >= 6
    for link in links:
        path = report.parent / link
        assert path.is_file(), link
        assert path.read_bytes()[:8] == PNG_MAGIC
    written = sorted(p.name for p in (report.parent / "figures").glob("*.png"))
    assert written == sorted({Path(link).name for link in links})


def test_paper_tables_are_internally_consistent(quick):
    _ctx, _report, text = quick
    paper = sections_of(text)["paper"]
    search = table_with(paper, "expanded", "expanded / A*", "length / A*")
    for r in search:
        assert r["status"] == "ok"
        if r["algorithm"] == "A*":
            assert num(r["expanded / A*"]) == 1.0 and num(r["length / A*"]) == 1.0
        assert num(r["length / A*"]) >= 1.0 - 1e-3  # A* is optimal
    crit = table_with(paper, "raw nodes", "critical nodes", "critical length")
    assert len(crit) == len(search)
    for r in crit:
        assert int(r["critical nodes"]) <= int(r["raw nodes"])
        assert num(r["critical length"]) <= num(r["raw length"]) + 1e-3
        assert num(r["critical / raw"]) <= 1.0 + 1e-3
        assert int(r["critical turns"]) <= int(r["critical nodes"]) - 2 or \
            int(r["critical nodes"]) <= 2
    smooth = table_with(paper, "smoother", "in inflation zone", "in obstacle")
    assert len(smooth) >= 3
    for r in smooth:
        bad, samples = fraction(r["in inflation zone"])
        assert 0 <= int(r["in obstacle"]) <= bad <= samples
        assert (samples > 0 and num(r["duration s"]) > 0) or r["note"].startswith("FAILED")


def test_scenario_tables_are_internally_consistent(quick):
    _ctx, _report, text = quick
    secs = sections_of(text)
    for key in ("movingai", "rosmaps"):
        rows = table_with(secs[key], "success", "expansions / A* (median)")
        for r in rows:
            ok, n = fraction(r["success"])
            assert ok <= n == int(r["n"])
            used, ok2 = fraction(r["min snap used"])
            assert used <= ok2 == ok
            if ok:
                assert num(r["critical / ref (median)"]) <= num(r["raw / ref (median)"]) + 1e-9
                assert num(r["raw / ref (median)"]) <= num(r["raw / ref (p90)"]) + 1e-9
                assert num(r["raw / ref (median)"]) >= 1.0 - 1e-3  # nothing beats the optimum
            if r["algorithm"] == "A*" and ok:
                assert num(r["expansions / A* (median)"]) == 1.0
                assert num(r["raw / ref (median)"]) == pytest.approx(1.0, abs=1e-3)


def test_records_are_internally_consistent(quick):
    ctx, _report, _text = quick
    for key in ("movingai", "rosmaps"):
        recs = ctx.data[key]["records"]
        assert recs
        for r in recs:
            if r["status"] != "ok":
                continue
            assert r["critical_nodes"] <= r["raw_nodes"]
            assert r["critical_length"] <= r["raw_length"] + 1e-9
            assert r["critical_ratio"] <= r["raw_ratio"] + 1e-12
            assert r["expanded"] >= r["raw_nodes"] - 2 >= 0 or r["raw_nodes"] <= 2
            assert r["search_ms"] <= r["total_ms"]
            if r["algorithm"] == "astar":
                assert r["exp_ratio"] == 1.0
    paper = ctx.data["paper"]
    for (size, algo), r in paper["records"].items():
        assert size in PAPER_SIZES and r["status"] == "ok"


def test_peers_section_checks_movement_rules(quick):
    """The peers are dev requirements (requirements-bench.txt via requirements-dev.txt), so
    both must be installed and compared here; the 'not installed' report has its own test
    (test_missing_peers_and_missing_maps_are_reported)."""
    _ctx, _report, text = quick
    sec = sections_of(text)["peers"]
    status = table_with(sec, "peer", "status")
    assert {r["peer"] for r in status} == {"nano-astar", "python-pathfinding"}
    assert all(r["status"].startswith("installed") for r in status), status
    assert "nothing to compare" not in sec
    rules = table_with(sec, "case", "our rule", "same")
    assert {r["peer"] for r in rules} == {r["peer"] for r in status
                                          if r["status"].startswith("installed")}
    for r in table_with(sec, "pairs", "path found", "valid under our rule"):
        found, n = fraction(r["path found"])
        valid, n2 = fraction(r["valid under our rule"])
        same, n3 = fraction(r["length = our A*"])
        assert valid <= found <= n == n2 == n3 == int(r["pairs"]) and same <= found


def test_missing_peers_and_missing_maps_are_reported(tmp_path, monkeypatch):
    class Missing:
        name = "fake-peer"

        def __init__(self):
            raise ImportError("no module named fake", name="fake_peer")

    monkeypatch.setattr(peers, "PEERS", (Missing,))
    ctx = common.BenchContext(tmp_path, None, quick=True, progress=False)
    sec = peers.run(ctx)[0]
    assert "| fake-peer | not installed (fake_peer) |" in sec.body
    assert movingai.run(ctx)[0].body.startswith("Not run")
    rc = main(["--quick", "--out", str(tmp_path), "--maps", str(tmp_path / "none"),
               "--only", "movingai,rosmaps", "--no-progress"])
    assert rc == 0
    text = (tmp_path / "results.md").read_text()
    assert set(sections_of(text)) == {"movingai", "rosmaps"}
    assert "Not run: the Moving AI maps were not found" in text


def test_only_keeps_the_other_sections(tmp_path):
    path = tmp_path / "results.md"
    a, b = common.Section("paper", "Paper", "old paper\n"), common.Section("peers", "P", "x\n")
    common.assemble(path, "# head", [a, b], REPORT_ORDER)
    for note in ("first re-run", "second re-run"):
        common.assemble(path, "# head 2", [common.Section("peers", "P", "new peers\n")],
                        REPORT_ORDER, keep_others=True, rerun_note=note)
    text = path.read_text()
    secs = sections_of(text)
    assert "old paper" in secs["paper"] and "new peers" in secs["peers"]
    assert "# head\n" in text and "# head 2" not in text  # the full run's header is kept
    assert "Partly re-run: second re-run" in text and "first re-run" not in text
    with pytest.raises(SystemExit):
        run_bench(["--only", "nonsense", "--out", str(tmp_path)])


def test_progress_bar_prints_quarters_when_not_a_terminal(capsys):
    with common.Progress(8, "work", stream=sys.stdout) as bar:
        for _ in range(8):
            bar.update()
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "work: 8 steps"
    assert [ln.split(" (")[0] for ln in lines[1:]] == [f"work: {k}/8" for k in (2, 4, 6, 8)]


def test_subsample_is_deterministic_and_bounded_per_range():
    scen = [Scenario(0, "m", 100, 100, 0, 0, 1, 1, float(opt)) for opt in range(0, 300)]
    pick = movingai.subsample(scen, 3)
    assert pick == movingai.subsample(scen, 3)
    ranges = [movingai.range_index(s.optimal, movingai.RANGE_EDGES) for s in pick]
    assert max(np.bincount(ranges)) == 3
    assert len(set(ranges)) == len({movingai.range_index(s.optimal, movingai.RANGE_EDGES)
                                    for s in scen})
    assert pick[0].optimal == 0.0  # range ends are included


def test_shipped_paper_maps_equal_the_generator_output(tmp_path):
    written = write_paper_maps(tmp_path)
    assert [p.name for p in written] == [f"paper_{s}.yaml" for s in PAPER_SIZES]
    for path in written:
        for suffix in (".yaml", ".pgm"):
            shipped = DATA_MAPS_DIR / path.with_suffix(suffix).name
            assert shipped.read_bytes() == path.with_suffix(suffix).read_bytes(), shipped
    for size in PAPER_SIZES:
        loaded = load_map_server_yaml(DATA_MAPS_DIR / f"paper_{size}.yaml")
        grid, _s, _g = paper_scenario(size)
        assert np.array_equal(loaded.data, grid.data)
        assert (loaded.resolution, loaded.origin_x, loaded.origin_y) == (1.0, 0.0, 0.0)


def test_smoothing_section_compares_the_smoothers_on_the_same_paths(quick):
    _ctx, _report, text = quick
    sec = sections_of(text)["smoothing"]
    rows = tables_of(sec)[0][1]
    names = {r[1] for r in rows}
    assert {"corridor", "minimum snap", "Bézier", "stop-and-turn"} <= names
    per_group = {}
    for r in rows:  # every smoother smoothed the same number of plans in a group
        per_group.setdefault(r[0], set()).add(r[2])
    assert all(len(v) == 1 for v in per_group.values()), per_group
    assert "corridor_boxes" not in sec and "smoothing_corridor.png" in sec
    for n in ("1. smooth", "2. duration", "3. smoothing time", "4. max curvature"):
        assert n in sec


def test_changed_costmap_puts_one_seeded_lethal_block_clear_of_the_kept_cells():
    """The latency benchmarks' live-costmap update: a new map with one lethal block of 0.6 m
    (20 cells at 3 cm), the same for the same (seed, i), clear of the kept cells, the input
    untouched."""
    from biastar_ms_ros.bench.costmaps import changed_costmap
    from biastar_ms_ros.planning.grid import GridMap

    base = GridMap(width=200, height=120, resolution=0.03, origin_x=-1.0, origin_y=2.0,
                   data=np.zeros((120, 200), dtype=np.int16), frame_id="map")
    keep = [(60, 100), (10, 10)]
    a = changed_costmap(base, 3, 7, keep)
    assert not np.any(np.asarray(base.data))  # a new map
    rows, cols = np.nonzero(np.asarray(a.data) == 100)
    assert len(rows) == 20 * 20
    assert rows.max() - rows.min() == 19 and cols.max() - cols.min() == 19
    for kr, kc in keep:  # at least one block side away from each kept cell
        assert not (rows.min() - 20 <= kr < rows.max() + 21 and cols.min() - 20 <= kc < cols.max() + 21)
    b = changed_costmap(base, 3, 7, keep)
    assert np.array_equal(np.asarray(a.data), np.asarray(b.data))
    c = changed_costmap(base, 4, 7, keep)
    assert not np.array_equal(np.asarray(a.data), np.asarray(c.data))
    assert (a.width, a.height, a.resolution, a.origin_x, a.origin_y, a.frame_id) == \
        (base.width, base.height, base.resolution, base.origin_x, base.origin_y, base.frame_id)
