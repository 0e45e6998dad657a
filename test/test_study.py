"""Issue 8 trade-off study (`python -m biastar_ms_ros.bench.study`) and the landmark heuristic.

The quick study (arena, a few scenarios) runs once per module; the tests check its structure
and that its numbers agree with each other and with the definitions (A* is the reference and
optimal, critical paths are never longer than raw ones, the objective table is the medians of
the records, ...), never how good a variant is: that is what the study measures.
The differential heuristic (``search(..., landmarks=K)``) that the proposed preset uses is
tested here on small synthetic grids: admissible (A* stays optimal), validated, cached.
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from biastar_ms_ros.bench import study
from biastar_ms_ros.bench.common import BenchContext
from biastar_ms_ros.planning import search as srch
from biastar_ms_ros.io import Scenario, load_movingai_scen
from biastar_ms_ros.planning.planner import BALANCED_PRESET, PlannerConfig

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick(shared_maps):
    return study.run_study(shared_maps / "movingai", quick=True, progress=False)


def _by(records, *keys):
    out: dict = {}
    for r in records:
        out.setdefault(tuple(r[k] for k in keys), []).append(r)
    return out


# ------------------------------------------------------------------------------------------
# Structure and consistency of a quick run
# ------------------------------------------------------------------------------------------
def test_every_scenario_has_one_record_per_variant(quick):
    keys = [v.key for v in quick.variants]
    assert keys[0] == "astar" and len(set(keys)) == len(keys)
    assert {"astar", "bidirectional", "paper", "w1.5", "w2", "w3", "nexp", "balanced"} <= set(keys)
    assert quick.maps == [study.QUICK_MAP]
    for (_m, _s), recs in _by(quick.records, "map", "scenario").items():
        assert [r["variant"] for r in recs] == keys
        assert len({(r["optimal"], r["long"], r["range"]) for r in recs}) == 1


def test_samples_are_the_long_half_and_the_ranges(quick, shared_maps):
    scen = load_movingai_scen(shared_maps / "movingai" / f"{study.QUICK_MAP}.map.scen")
    med = float(np.median([s.optimal for s in scen]))
    astar = [r for r in quick.records if r["variant"] == "astar"]
    long_ = [r for r in astar if r["long"]]
    n_long_total = sum(s.optimal >= med for s in scen)
    assert len(long_) == min(study.QUICK_N_LONG, n_long_total)
    assert all(r["optimal"] >= med for r in long_)
    for r in astar:
        assert r["optimal"] == scen[r["scenario"]].optimal
        assert r["range"] == study.range_index(r["optimal"])
    assert quick.medians[study.QUICK_MAP] == pytest.approx(med)


def test_astar_is_the_optimal_reference(quick):
    for r in quick.records:
        assert r["status"] == "ok"
        assert r["raw"] >= r["optimal"] - 0.01  # .scen lengths are rounded to >= 2 decimals
        if r["variant"] == "astar":
            assert r["exp_ratio"] == 1.0
            assert r["raw"] == pytest.approx(r["optimal"], abs=0.01)
    by_scen = _by(quick.records, "scenario")
    for recs in by_scen.values():
        ref = next(r for r in recs if r["variant"] == "astar")
        lm = next(r for r in recs if r["variant"] == "astar_lm")
        assert lm["raw"] == pytest.approx(ref["raw"], abs=1e-9)  # landmarks keep A* optimal
        for r in recs:
            assert r["exp_ratio"] == pytest.approx(r["expanded"] / ref["expanded"])


def test_critical_paths_are_not_longer_than_raw(quick):
    for r in quick.records:
        for m in study.CRITICAL_METHODS:
            assert 0 < r[m] <= r["raw"] + 1e-9
            assert r[f"{m}_ratio"] == pytest.approx(r[m] / r["optimal"])
            assert r[f"{m}_ms"] >= 0


def test_identical_raw_paths_share_critical_results(shared_maps):
    # Two variants with the same search find the same path: the critical nodes are computed
    # once (memo), so even the critical node times are identical.
    a = study.Variant("astar", "A*", dict(algorithm="astar", heuristic="none"))
    b = study.Variant("again", "A* again", dict(algorithm="astar", heuristic="none"))
    scen = load_movingai_scen(shared_maps / "movingai" / f"{study.QUICK_MAP}.map.scen")[-1]
    recs = study.run_scenarios(str(shared_maps / "movingai" / f"{study.QUICK_MAP}.map"),
                               [(0, scen.start_cell, scen.goal_cell, scen.optimal, True)], [a, b])
    assert [r["variant"] for r in recs] == ["astar", "again"]
    for k in ("raw", "expanded", "paper", "theta", "paper_ms", "theta_ms"):
        assert recs[0][k] == recs[1][k]


def test_balanced_variant_is_the_planner_preset(quick):
    v = next(x for x in quick.variants if x.key == "balanced")
    cfg = PlannerConfig(algorithm="balanced").resolved()
    assert v.search["algorithm"] == cfg.algorithm
    assert v.search["heuristic"] == (None if cfg.heuristic == "auto" else cfg.heuristic)
    assert v.search["target"] == (None if cfg.heuristic_target == "auto"
                                  else cfg.heuristic_target)
    assert v.critical == cfg.critical_method
    has_proposed = any(x.key == "balanced_lm" for x in quick.variants)
    assert has_proposed == (dict(BALANCED_PRESET) != study.PROPOSED_PRESET)


def test_objective_rows_are_medians_of_the_records(quick):
    for key in ("balanced", "balanced_lm"):
        if not any(v.key == key for v in quick.variants):
            continue
        method = next(v.critical for v in quick.variants if v.key == key)
        for row in study.objective(quick, key):
            recs = [r for r in quick.records if r["variant"] == key and r["long"]
                    and r["map"] == row["map"]]
            assert row["n"] == len(recs)
            assert row["critical"] == pytest.approx(np.median([r[f"{method}_ratio"]
                                                               for r in recs]))
            assert row["expansions"] == pytest.approx(np.median([r["exp_ratio"] for r in recs]))
            assert row["meets"] == (row["critical"] <= study.OBJECTIVE_CRITICAL
                                    and row["expansions"] <= study.OBJECTIVE_EXPANSIONS)


def test_section_tables_and_figure(quick, tmp_path):
    ctx = BenchContext(out_dir=tmp_path, maps_dir=None, quick=True, progress=False)
    fig = study.tradeoff_figure(quick, ctx.figure("study_tradeoff.png"))
    assert fig.read_bytes()[:8] == PNG_MAGIC
    text = study.body(quick, fig, ctx)
    assert "](figures/study_tradeoff.png)" in text
    for v in quick.variants:
        assert f"`{v.key}`" in text
    # Trade-off table: one row per variant, its expansions column = the summary's median.
    header = next(line for line in text.splitlines() if line.startswith("| variant | search |"))
    cols = [c.strip() for c in header.strip("|").split("|")]
    rows = {c[0]: c for c in ([x.strip() for x in line.strip("|").split("|")]
                              for line in text.splitlines()
                              if line.startswith("| `") and len(line.split("|")) == len(cols) + 2)}
    assert set(rows) == {f"`{v.key}`" for v in quick.variants}
    i = cols.index("expansions / A*")
    for v in quick.variants:
        s = study.summary(study.select_records(quick, v.key, long=True))
        assert float(rows[f"`{v.key}`"][i]) == pytest.approx(s["exp_ratio"], abs=5e-4)
    assert re.search(r"meets the objective on \d+ of 1 maps", text)


def test_section_without_maps(tmp_path):
    ctx = BenchContext(out_dir=tmp_path, maps_dir=tmp_path / "absent", quick=True,
                       progress=False)
    (sec,) = study.run(ctx)
    assert sec.key == study.KEY and "Not run" in sec.body


def test_console_entry_prints_the_tables(shared_maps, capsys):
    variants = study.variants()
    assert study.main(["--quick", "--no-progress", "--maps", str(shared_maps / "movingai")]) == 0
    out = capsys.readouterr().out
    assert "### Objective" in out and "| variant | search |" in out
    assert all(f"`{v.key}`" in out for v in variants)
    assert study.main(["--maps", "/nonexistent/folder"]) == 2


def test_worker_processes_give_the_same_records(shared_maps):
    vl = [v for v in study.variants() if v.key in ("astar", "paper", "balanced")]
    kw = dict(quick=True, n_long=2, per_range=0, progress=False, variant_list=vl)
    one = study.run_study(shared_maps / "movingai", jobs=1, **kw)
    two = study.run_study(shared_maps / "movingai", jobs=2, **kw)
    strip = lambda recs: [{k: v for k, v in r.items() if not k.endswith("_ms")}  # noqa: E731
                          for r in recs]
    assert strip(one.records) == strip(two.records)
    with pytest.raises(ValueError):
        study.run_study(shared_maps / "movingai", jobs=1, variant_list=vl[1:], quick=True,
                        progress=False)


# ------------------------------------------------------------------------------------------
# Scenario selection
# ------------------------------------------------------------------------------------------
def _scen(lengths):
    return [Scenario(0, "m", 10, 10, 0, 0, 1, 1, float(x)) for x in lengths]


def test_select_long_half_and_ranges():
    lengths = [5, 100, 20, 300, 40, 700, 8, 1500, 60, 250]
    chosen, long_set = study.select(_scen(lengths), n_long=3, per_range=1)
    med = float(np.median(lengths))
    longs = [i for i in range(len(lengths)) if lengths[i] >= med]
    assert long_set <= set(longs) and len(long_set) == 3
    assert chosen == sorted(chosen) and long_set <= set(chosen)
    ranges = {study.range_index(x) for x in lengths}
    assert ranges <= {study.range_index(lengths[i]) for i in chosen}
    assert study.select(_scen(lengths), 3, 1) == (chosen, long_set)  # deterministic
    everything, all_long = study.select(_scen(lengths), n_long=100, per_range=100)
    assert everything == list(range(len(lengths))) and all_long == set(longs)
    assert study.select([], 3, 1) == ([], set())


# ------------------------------------------------------------------------------------------
# Differential (landmark) heuristic of the search
# ------------------------------------------------------------------------------------------
def _random_grid(seed: int, shape=(40, 50), density=0.3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    blocked = rng.random(shape) < density
    blocked[:, 20] = True  # a wall with one gap: a heuristic depression for Euclidean h
    blocked[35, 20] = False
    return blocked


def _free_pairs(blocked, n, seed):
    rng = np.random.default_rng(seed)
    free = np.argwhere(~blocked)
    return [(tuple(map(int, free[i])), tuple(map(int, free[j])))
            for i, j in rng.integers(0, len(free), size=(n, 2))]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_landmarks_keep_astar_optimal_and_help(seed):
    blocked = _random_grid(seed)
    sg = srch.SearchGrid(blocked)
    fewer = 0
    pairs = _free_pairs(blocked, 25, seed)
    for s, g in pairs:
        ref = srch.search(sg, s, g, algorithm="astar", heuristic="none")
        lm = srch.search(sg, s, g, algorithm="astar", heuristic="none", landmarks=4)
        assert lm.status == ref.status
        if ref.status == "ok":
            assert lm.length_cells == pytest.approx(ref.length_cells, abs=1e-9)
            fewer += lm.expanded < ref.expanded
        for algo, target in (("optimized", "current"), ("optimized", "end"),
                             ("bidirectional", "end")):
            r = srch.search(sg, s, g, algorithm=algo, heuristic="weighted", weight=1.5,
                            target=target, landmarks=3)
            assert r.status == ref.status
            if r.status == "ok":
                assert r.length_cells >= ref.length_cells - 1e-9
                steps = np.abs(np.diff(r.path, axis=0))
                assert np.all(steps.max(axis=1) == 1) and not blocked[tuple(r.path.T)].any()
    assert fewer > 0


def test_landmark_distances_are_exact_lower_bounds_and_cached(monkeypatch):
    from biastar_ms_ros.planning.search import landmarks as lmod
    dijkstras = []
    real = lmod._distances
    monkeypatch.setattr(lmod, "_distances", lambda *a: dijkstras.append(a[1]) or real(*a))
    blocked = _random_grid(5)
    blocked[:, 40] = True  # cut off a second component (cols 41..49)
    sg = srch.SearchGrid(blocked)
    two = srch.landmark_distances(sg, 2)
    assert len(dijkstras) == 3  # the seed and two landmarks
    four = srch.landmark_distances(sg, 4)
    assert len(two) == 2 and len(four) == 4
    # extended, not recomputed: two more Dijkstras, the first two tables unchanged
    assert len(dijkstras) == 5 and np.array_equal(four[:2], two)
    assert np.array_equal(srch.landmark_distances(sg, 2), two) and len(dijkstras) == 5
    # Each table holds exact grid distances from its landmark (a cell of the largest
    # component): A* from the landmark to other cells agrees.
    for d in four:
        arr = np.frombuffer(d, dtype=np.float64).reshape(sg.height + 2, sg.padded_width)
        inner = arr[1:-1, 1:-1]
        assert np.all(inner[:, 41:] == 0)  # other component: 0 (no information)
        far = tuple(map(int, np.unravel_index(np.argmax(inner), inner.shape)))
        assert far[1] < 40 and inner[far] > 0
        zeros = [tuple(map(int, c)) for c in np.argwhere((inner == 0) & ~blocked)]
        lm_cell = [c for c in zeros
                   if srch.search(sg, c, far, algorithm="astar", heuristic="none").length_cells
                   == pytest.approx(inner[far], abs=1e-9)]
        assert len(lm_cell) == 1
        for _s, g in _free_pairs(blocked, 8, 3):
            if inner[g] > 0:
                r = srch.search(sg, lm_cell[0], g, algorithm="astar", heuristic="none")
                assert r.status == "ok" and inner[g] == pytest.approx(r.length_cells, abs=1e-9)
    # Searches inside the component without landmark information are still optimal.
    free_small = [tuple(map(int, c)) for c in np.argwhere(~blocked[:, 41:]) + [0, 41]]
    s, g = free_small[0], free_small[-1]
    ref = srch.search(sg, s, g, algorithm="astar", heuristic="none")
    lm = srch.search(sg, s, g, algorithm="astar", heuristic="none", landmarks=4)
    assert lm.status == ref.status
    if ref.status == "ok":
        assert lm.length_cells == pytest.approx(ref.length_cells, abs=1e-9)


@pytest.mark.parametrize("bad", [-1, 65, 1.5, "4", True, None])
def test_landmarks_invalid_values(bad):
    sg = srch.SearchGrid(np.zeros((5, 5), dtype=bool))
    r = srch.search(sg, (0, 0), (4, 4), landmarks=bad)
    assert r.status == "invalid_input" and "landmarks" in r.message


def test_landmarks_on_a_grid_without_moves():
    blocked = np.ones((4, 4), dtype=bool)
    blocked[1, 1] = False  # one free cell, no legal move anywhere
    sg = srch.SearchGrid(blocked)
    assert all(not any(d) for d in srch.landmark_distances(sg, 2))
    r = srch.search(sg, (1, 1), (1, 1), landmarks=2)
    assert r.status == "ok" and r.length_cells == 0.0
    assert math.isfinite(srch.search(srch.SearchGrid(np.zeros((3, 3), bool)), (0, 0), (2, 2),
                                     landmarks=1).length_cells)


# ------------------------------------------------------------------------------------------
# Issue 22: the tails against A* + theta, the bounded preset, the costmap mode
# ------------------------------------------------------------------------------------------
def test_tails_rows_are_the_records_against_astar_theta(quick):
    rows = study.tails(quick)
    assert {r["variant"] for r in rows} >= {"balanced", "bounded"}
    astar = {(r["map"], r["scenario"]): r for r in quick.records if r["variant"] == "astar"}
    for row in rows:
        recs = [r for r in quick.records if r["variant"] == row["variant"] and r["long"]
                and r["map"] == row["map"] and r["status"] == "ok"]
        ratios = [r["theta"] / astar[(r["map"], r["scenario"])]["theta"] for r in recs]
        assert row["median"] == pytest.approx(np.median(ratios))
        assert row["worst"] == pytest.approx(max(ratios))
        assert row["meets"] == (row["median"] <= study.TAIL_MEDIAN
                                and row["worst"] <= study.TAIL_WORST
                                and row["expansions"] <= study.TAIL_EXPANSIONS)
        # the floor: A*'s path cells over A*'s expansions
        ref = [r for r in quick.records if r["variant"] == "astar" and r["long"]
               and r["map"] == row["map"]]
        assert row["floor"] == pytest.approx(np.median([r["nodes"] / r["expanded"]
                                                        for r in ref]))
    assert "theta / A*+theta (worst)" in study.tails_table(quick)


def test_bounded_variant_is_the_planner_preset_and_keeps_its_raw_bound(quick):
    from biastar_ms_ros.planning.planner import BOUNDED_OCCUPANCY_PRESET, BOUNDED_PRESET

    v = next(x for x in quick.variants if x.key == "bounded")
    # occupancy mode: jump point search, optimal; costmap mode: the weighted A* preset
    assert v.search["algorithm"] == BOUNDED_OCCUPANCY_PRESET["algorithm"] == "jps"
    assert v.search["landmarks"] == BOUNDED_OCCUPANCY_PRESET["landmarks"] == 8
    assert v.costmap["algorithm"] == BOUNDED_PRESET["algorithm"]
    assert v.costmap["weight"] == BOUNDED_PRESET["weight"]
    assert v.costmap["landmarks"] == BOUNDED_PRESET["landmarks"]
    wa = next(x for x in quick.variants if x.key == "bounded_wa")
    assert wa.search == v.costmap and wa.occupancy_only
    astar = {(r["map"], r["scenario"]): r["raw"] for r in quick.records
             if r["variant"] == "astar"}
    for r in quick.records:
        if r["variant"] == "bounded":
            assert r["status"] == "ok" and r["scanned"] > 0
            assert r["raw"] == pytest.approx(astar[(r["map"], r["scenario"])], abs=1e-9)
        if r["variant"] == "bounded_wa":
            assert r["status"] == "ok"
            assert r["raw"] <= BOUNDED_PRESET["weight"] * r["optimal"] * (1 + 1e-7)
    assert "cells scanned / A*'s expansions" in study.tails_table(quick)


def test_costmap_mode_records_and_table(shared_maps):
    vl = [v for v in study.variants() if v.key in ("astar", "paper", "bounded")]
    recs = study.run_costmap_study(shared_maps, quick=True, variant_list=vl)
    maps = {r["map"] for r in recs}
    assert len(maps) == 2  # one ROS map and the small warehouse
    for (_m, _p), rs in _by(recs, "map", "pair").items():
        assert [r["variant"] for r in rs] == ["astar", "paper", "bounded"]
        a = rs[0]
        assert a["cost_ratio"] == 1.0 and a["exp_ratio"] == 1.0
        for r in rs:
            assert r["status"] == "ok"
            assert r["cost_ratio"] >= 1.0 - 1e-9  # A* is cost-optimal on the cost grid
            assert r["theta_cost"] <= r["cost"] * (1 + 1e-9)  # theta never costs more
        assert rs[2]["cost_ratio"] <= 1.05 * (1 + 1e-9)  # bounded's proved bound
    table = study.costmap_table(recs, vl)
    assert table.count("\n") == len(vl) + 2 and "`bounded`" in table  # header, rule, rows
