"""``biastar-plan`` in-process: ``cli.main(argv)`` with the output captured.

Maps are written by the tests (Moving AI text: coordinates are cells, x = column, y = row),
so every expected status, cell and length is known by hand. docs/robustness.md (status
table, CLI column) names these tests.
"""
from __future__ import annotations

import json
import math
import struct
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest

from biastar_ms_ros import cli
from biastar_ms_ros.planning import planner as planner_mod
from biastar_ms_ros.planning.config import cli_flag, config_fields
from biastar_ms_ros.planning.planner import Planner, PlannerConfig

# A wall two cells thick (columns 3-4) splits the map; row 2 is a free corridor of the left part.
SPLIT = ["...@@....",
         "...@@....",
         "...@@....",
         "...@@....",
         "...@@...."]


def write_map(path: Path, rows: list[str]) -> Path:
    path.write_text(f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n"
                    + "\n".join(rows) + "\n")
    return path


def write_png(path: Path, width: int, height: int, rows: bytes | None = None) -> Path:
    """An 8-bit gray PNG; ``rows`` (filter byte + pixels per row) default: all white."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(
            ">I", zlib.crc32(kind + body))
    if rows is None:
        rows = (b"\x00" + b"\xff" * width) * height
    path.write_bytes(b"\x89PNG\r\n\x1a\n"
                     + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(rows, 9)) + chunk(b"IEND", b""))
    return path


def write_yaml(path: Path, image: str, **overrides) -> Path:
    doc = dict(image=image, resolution=0.1, origin="[0.0, 0.0, 0.0]", negate=0,
               occupied_thresh=0.65, free_thresh=0.196)
    doc.update(overrides)
    path.write_text("".join(f"{k}: {v}\n" for k, v in doc.items()))
    return path


@pytest.fixture
def split_map(tmp_path) -> Path:
    return write_map(tmp_path / "split.map", SPLIT)


def strict_json(line: str) -> dict:
    """Parse one line as strict JSON (NaN / Infinity are not JSON)."""
    def reject(name):
        raise AssertionError(f"non-strict JSON constant {name} in {line[:80]}")
    return json.loads(line, parse_constant=reject)


def run_json(capsys, argv: list[str]) -> list[dict]:
    """Run the CLI with --json; exit code 0, every stdout line strict JSON, stderr empty."""
    code = cli.main(argv + ["--json", "--no-trajectory"])
    out, err = capsys.readouterr()
    assert code == 0, err
    lines = out.splitlines()
    assert lines, "no output"
    return [strict_json(line) for line in lines]


def run_error(capsys, argv: list[str]) -> str:
    """Run the CLI expecting a bad argument or file: exit 2, one stderr line, no stdout."""
    code = cli.main(argv)
    out, err = capsys.readouterr()
    assert code == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("biastar-plan: error: "), err
    return lines[0]


# ===================================================================== one line per status
@pytest.mark.parametrize("start, goal, extra, status, fragment", [
    ((0, 2), (2, 0), [], "ok", ""),
    ((-1, 2), (2, 0), [], "start_outside_map", "start (-0.500, 2.500) is outside the map"),
    ((0, 2), (9, 0), [], "goal_outside_map", "goal (9.500, 0.500) is outside the map"),
    ((3, 2), (0, 0), [], "start_occupied", "start cell (2, 3) is inside an obstacle"),
    ((0, 2), (4, 4), [], "goal_occupied", "goal cell (4, 4) is inside an obstacle"),
    ((0, 2), (8, 2), [], "no_path", "goal cell (2, 8) is not reachable from start cell (2, 0)"),
    ((0, 0), (2, 4), ["--time-limit", "1e-9"], "timeout", "time limit"),
], ids=["ok", "start_outside_map", "goal_outside_map", "start_occupied", "goal_occupied",
        "no_path", "timeout"])
def test_a_json_line_for_every_status(capsys, split_map, start, goal, extra, status, fragment):
    argv = [str(split_map), "--start", *map(str, start), "--goal", *map(str, goal), *extra]
    (line,) = run_json(capsys, argv)
    assert line["status"] == status and fragment in line["message"]
    assert line["units"] == "cells"
    if status == "ok":
        # (0, 2) -> (2, 0): two diagonal steps, a known length of 2 sqrt 2 cells.
        assert line["raw"][0] == [0.0, 2.0] and line["raw"][-1] == [2.0, 0.0]
        assert line["raw_length"] == pytest.approx(2 * math.sqrt(2), abs=1e-9)
        assert line["critical_length"] == pytest.approx(2 * math.sqrt(2), abs=1e-9)
    else:
        assert line["raw"] == [] and line["critical"] == []


def test_invalid_input_is_a_json_line(capsys, split_map, monkeypatch):
    # A stage that fails inside the planner (here: the smoother runs out of memory) is an
    # invalid_input result at the planner boundary; the CLI prints it as any other status.
    def out_of_memory(*args, **kwargs):
        raise MemoryError("stand-in")
    monkeypatch.setattr(planner_mod, "smooth_safe", out_of_memory)
    (line,) = run_json(capsys, [str(split_map), "--start", "0", "2", "--goal", "2", "0"])
    assert line["status"] == "invalid_input"
    assert line["message"] == "planning failed: MemoryError: stand-in"


def test_human_output_names_the_status(capsys, split_map):
    assert cli.main([str(split_map), "--start", "0", "2", "--goal", "8", "2"]) == 0
    out, err = capsys.readouterr()
    assert out.splitlines() == ["status: no_path (goal cell (2, 8) is not reachable from "
                                "start cell (2, 0))"] and err == ""


def test_non_finite_metrics_are_null(capsys, split_map, monkeypatch):
    real_plan = Planner.plan

    def plan_with_inf(self, *args, **kwargs):
        res = real_plan(self, *args, **kwargs)
        res.metrics.update(integrated_snap_sq=math.inf, max_curvature=math.nan)
        return res
    monkeypatch.setattr(Planner, "plan", plan_with_inf)
    (line,) = run_json(capsys, [str(split_map), "--start", "0", "2", "--goal", "2", "0"])
    assert line["status"] == "ok"
    assert line["metrics"]["integrated_snap_sq"] is None
    assert line["metrics"]["max_curvature"] is None
    assert line["metrics"]["raw_nodes"] == 3


def test_a_library_printing_on_stdout_does_not_break_the_json_lines(capfd, split_map,
                                                                      monkeypatch):
    """OSQP's C code prints ``ERROR in validate_data`` with printf: that must go to stderr."""
    import osqp
    import scipy.sparse as sp
    real_plan = Planner.plan

    def plan_after_an_osqp_error(self, *args, **kwargs):
        solver = osqp.OSQP()
        with pytest.raises(Exception):
            solver.setup(P=sp.csc_matrix(np.eye(1)), q=np.zeros(1), A=sp.csc_matrix(np.eye(1)),
                         l=np.array([2.0]), u=np.array([1.0]), verbose=False)
        print("python-level chatter")
        return real_plan(self, *args, **kwargs)
    monkeypatch.setattr(Planner, "plan", plan_after_an_osqp_error)
    code = cli.main([str(split_map), "--scen", str(write_scen(split_map)), "--json",
                     "--no-trajectory"])
    out, err = capfd.readouterr()
    assert code == 0
    assert [strict_json(line)["status"] for line in out.splitlines()] == ["ok", "no_path"]
    assert "ERROR in validate_data" in err and "python-level chatter" in err


# ===================================================================== --scen
def write_scen(map_path: Path, size: tuple[int, int] = (9, 5)) -> Path:
    w, h = size
    path = map_path.with_suffix(".map.scen")
    path.write_text("version 1\n"
                    f"0\tsplit.map\t{w}\t{h}\t0\t2\t2\t0\t2.82842712\n"
                    f"1\tsplit.map\t{w}\t{h}\t0\t2\t8\t2\t0\n")
    return path


def test_scen_lines_carry_the_scenario_and_match_its_optimum(capsys, split_map):
    lines = run_json(capsys, [str(split_map), "--scen", str(write_scen(split_map)),
                              "--algorithm", "astar"])
    assert [line["status"] for line in lines] == ["ok", "no_path"]
    first = lines[0]
    assert (first["start"], first["goal"], first["bucket"]) == ([0, 2], [2, 0], 0)
    assert first["raw"][0] == [0.0, 2.0] and first["raw"][-1] == [2.0, 0.0]
    assert first["raw_length"] == pytest.approx(first["optimal"], abs=1e-6)


@pytest.mark.parametrize("algorithm", ["astar", "bidirectional", "optimized", "balanced"])
def test_scen_on_a_real_map_against_the_scen_optimum(capsys, shared_maps, algorithm):
    movingai = shared_maps / "movingai"
    lines = run_json(capsys, [str(movingai / "arena.map"), "--scen",
                              str(movingai / "arena.map.scen"), "--first", "25",
                              "--algorithm", algorithm, "--smoother", "none"])
    assert len(lines) == 25 and all(line["status"] == "ok" for line in lines)
    for line in lines:
        assert line["raw"][0] == line["start"] and line["raw"][-1] == line["goal"]
        if algorithm == "astar":  # optimal (the file rounds to 6 digits)
            assert line["raw_length"] == pytest.approx(line["optimal"], abs=1e-4)
        else:
            assert line["raw_length"] >= line["optimal"] - 1e-4
        assert line["critical_length"] <= line["raw_length"] + 1e-9


def test_distance_option_reaches_the_search(capsys, shared_maps):
    """--distance octile: A* still returns the .scen optima, with fewer expansions in all
    than the default (Euclidean) on the same scenarios."""
    movingai = shared_maps / "movingai"
    argv = [str(movingai / "arena.map"), "--scen", str(movingai / "arena.map.scen"),
            "--first", "60", "--algorithm", "astar", "--smoother", "none"]
    runs = {d: run_json(capsys, argv + ["--distance", d]) for d in ("euclidean", "octile")}
    for line in runs["octile"]:
        assert line["status"] == "ok"
        assert line["raw_length"] == pytest.approx(line["optimal"], abs=1e-4)
    expanded = {d: sum(line["metrics"]["expanded"] for line in lines)
                for d, lines in runs.items()}
    assert expanded["octile"] < expanded["euclidean"], expanded


def test_scen_declaring_another_map_size_warns(capsys, split_map):
    scen = write_scen(split_map, size=(4000, 3000))
    code = cli.main([str(split_map), "--scen", str(scen), "--json", "--no-trajectory"])
    out, err = capsys.readouterr()
    assert code == 0 and len(out.splitlines()) == 2
    assert err.splitlines() == [f"biastar-plan: warning: {scen} declares map size 4000 x 3000 "
                                "but the map is 9 x 5; its scenarios may not belong to this map"]


def test_scen_of_the_right_size_does_not_warn(capsys, split_map):
    code = cli.main([str(split_map), "--scen", str(write_scen(split_map)), "--json"])
    assert code == 0 and capsys.readouterr().err == ""


# ===================================================================== exit code 2
BAD_ARGUMENTS = [
    (["--start", "0", "2"], "give --start X Y and --goal X Y, or --scen FILE"),
    (["--start", "0", "2", "--goal", "1"], "expected 2 arguments"),
    (["--start", "nan", "2", "--goal", "1", "1"], "--start must be finite numbers"),
    (["--start", "0", "2", "--goal", "1", "inf"], "--goal must be finite numbers"),
    (["--start", "0", "2", "--goal", "1", "1", "--algorithm", "dijkstra"], "invalid choice"),
    (["--start", "0", "2", "--goal", "1", "1", "--bogus"], "unrecognized arguments"),
    (["--start", "0", "2", "--goal", "1", "1", "--tolerance", "inf"],
     "--tolerance must be a number in [0, 1.79769e+308], got inf"),
    (["--start", "0", "2", "--goal", "1", "1", "--weight", "1e300"],
     "--weight must be a number in [1, 1e+06], got 1e+300"),
    (["--start", "0", "2", "--goal", "1", "1", "--max-velocity", "1e300"],
     "--max-velocity must be a number in [0.001, 100], got 1e+300"),
    (["--start", "0", "2", "--goal", "1", "1", "--max-acceleration", "nan"],
     "--max-acceleration must be a number in"),
    (["--start", "0", "2", "--goal", "1", "1", "--time-limit", "-1"], "--time-limit must be"),
    (["--start", "0", "2", "--goal", "1", "1", "--corridor-ramp-fraction", "0"],
     "--corridor-ramp-fraction must be a number in [0.01, 10], got 0"),
    (["--start", "0", "2", "--goal", "1", "1", "--corridor-ramp-fraction", "nan"],
     "--corridor-ramp-fraction must be a number in"),
    (["--start", "0", "2", "--goal", "1", "1", "--weight", "x"], "invalid float value"),
    (["--scen", "s.scen", "--first", "-1"], "--first must be >= 0"),
    (["--start", "0", "2", "--goal", "1", "1", "--max-map-cells", "0"],
     "--max-map-cells must be > 0"),
    (["--start", "0", "2", "--goal", "1", "1", "--landmarks", "99"],
     "--landmarks must be an integer in 0..64, got 99"),
    (["--start", "0", "2", "--goal", "1", "1", "--map-kind", "nav2"], "invalid choice"),
    (["--start", "0", "2", "--goal", "1", "1", "--cost-weight", "-1"],
     "--cost-weight must be a number in [0, 100], got -1"),
]


@pytest.mark.parametrize("args, fragment", BAD_ARGUMENTS, ids=[
    "no_goal", "goal_one_value", "start_nan", "goal_inf", "unknown_algorithm", "unknown_option",
    "tolerance_inf", "weight_1e300", "max_velocity_1e300", "max_acceleration_nan",
    "time_limit_negative", "ramp_fraction_0", "ramp_fraction_nan", "weight_text",
    "first_negative", "max_map_cells_0", "landmarks_99", "map_kind_unknown", "cost_weight_neg"])
def test_bad_arguments_exit_2_with_one_line(capsys, split_map, args, fragment):
    assert fragment in run_error(capsys, [str(split_map), *args])


def test_corridor_ramp_fraction_flag_reaches_the_config():
    args = cli.build_parser().parse_args(["m.map", "--smoother", "corridor",
                                          "--corridor-ramp-fraction", "0.5"])
    cfg = cli._config(args, movingai=True)
    assert cfg.smoother == "corridor" and cfg.corridor_ramp_fraction == 0.5
    default = cli._config(cli.build_parser().parse_args(["m.map"]), movingai=True)
    assert default.corridor_ramp_fraction == planner_mod.PlannerConfig().corridor_ramp_fraction


def test_no_arguments_at_all(capsys):
    assert "the following arguments are required: map" in run_error(capsys, [])


BAD_FILES = [
    ("missing_map", "Moving AI map file not found"),
    ("missing_yaml", "map YAML file not found"),
    ("map_is_a_directory", "Moving AI map file is a directory, not a file"),
    ("unknown_extension", "unknown map file type '.txt'"),
    ("truncated_movingai", "header says height 5 but the grid has 2 rows"),
    ("control_byte_in_a_row", "line 6: control byte 0x1c at column 4"),
    ("malformed_yaml", "unparsable YAML"),
    ("image_missing", "not found"),
    ("image_is_dev_zero", "image file is a character device, not a regular file"),
    ("image_is_a_directory", "image file is a directory, not a file"),
    ("resolution_1e300", "'resolution' 1e+300 m is outside the supported range [0.0001, 1000]"),
    ("resolution_1e-320", "is outside the supported range"),
    ("origin_1e308", "origin (1e+308, 0) is beyond the supported +-1e+06 m"),
    ("occupied_thresh_5", "'occupied_thresh' must be a number in [0, 1], got 5"),
    ("free_thresh_-3", "'free_thresh' must be a number in [0, 1], got -3"),
    ("png_bomb", "declares 15000 x 15000 = 225000000 cells, more than the maximum 100000000"),
    ("missing_scen", "Moving AI scenario file not found"),
]


@pytest.mark.parametrize("case, fragment", BAD_FILES, ids=[c for c, _ in BAD_FILES])
def test_bad_files_exit_2_with_one_line(capsys, tmp_path, split_map, case, fragment):
    png = write_png(tmp_path / "ok.png", 10, 10)
    argv_tail = ["--start", "0.05", "0.05", "--goal", "0.55", "0.55"]
    if case == "missing_map":
        target = tmp_path / "gone.map"
    elif case == "missing_yaml":
        target = tmp_path / "gone.yaml"
    elif case == "map_is_a_directory":
        target = tmp_path / "dir.map"
        target.mkdir()
    elif case == "unknown_extension":
        target = tmp_path / "x.txt"
        target.write_text("hello")
    elif case == "truncated_movingai":
        target = tmp_path / "short.map"
        target.write_text("type octile\nheight 5\nwidth 9\nmap\n" + "\n".join(SPLIT[:2]))
    elif case == "control_byte_in_a_row":
        target = tmp_path / "ctrl.map"
        rows = list(SPLIT)
        rows[1] = "...\x1c@...."  # splitlines() would cut this row in two
        target.write_text("type octile\nheight 5\nwidth 9\nmap\n" + "\n".join(rows) + "\n")
    elif case == "malformed_yaml":
        target = tmp_path / "bad.yaml"
        target.write_text("image: [unclosed\n")
    elif case == "missing_scen":
        target = split_map
        argv_tail = ["--scen", str(tmp_path / "gone.scen")]
    else:
        image, overrides = {
            "image_missing": (str(tmp_path / "none.png"), {}),
            "image_is_dev_zero": ("/dev/zero", {}),
            "image_is_a_directory": (str(tmp_path), {}),
            "resolution_1e300": (png.name, dict(resolution="1e300")),
            "resolution_1e-320": (png.name, dict(resolution="1e-320")),
            "origin_1e308": (png.name, dict(origin="[1e308, 0.0, 0.0]")),
            "occupied_thresh_5": (png.name, dict(occupied_thresh=5)),
            "free_thresh_-3": (png.name, dict(free_thresh=-3)),
            "png_bomb": (write_png(tmp_path / "bomb.png", 15000, 15000,
                                   rows=b"\x00" * 1000).name, {}),
        }[case]
        target = write_yaml(tmp_path / f"{case}.yaml", image, **overrides)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy overflow warnings either
        line = run_error(capsys, [str(target), *argv_tail])
    assert fragment in line and len(line) < 400


def test_max_map_cells_flag_caps_and_raises_the_limit(capsys, tmp_path):
    yaml_path = write_yaml(tmp_path / "m.yaml", write_png(tmp_path / "m.png", 20, 20).name)
    argv = [str(yaml_path), "--start", "0.05", "0.05", "--goal", "1.5", "1.5",
            "--robot-radius", "0"]
    assert "declares 20 x 20 = 400 cells, more than the maximum 399" in run_error(
        capsys, argv + ["--max-map-cells", "399"])
    (line,) = run_json(capsys, argv + ["--max-map-cells", "400"])
    assert line["status"] == "ok" and line["units"] == "m"


def test_huge_start_prints_a_short_number_and_no_warning(capsys, split_map):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (line,) = run_json(capsys, [str(split_map), "--start", "1e308", "2", "--goal", "2", "0"])
    assert line["status"] == "start_outside_map"
    assert line["message"] == "start (1e+308, 2.500) is outside the map"


def test_exit_code_is_0_whatever_the_status(split_map, capsys):
    for goal in (("2", "0"), ("8", "2"), ("9", "9")):
        assert cli.main([str(split_map), "--start", "0", "2", "--goal", *goal]) == 0
    capsys.readouterr()


# ===================================================================== options from the config
def test_every_config_field_is_reachable_from_the_command_line():
    """Each PlannerConfig field has an option generated from its spec (planning/config.py);
    a valid value other than the default reaches the configuration."""
    for f, s in config_fields(PlannerConfig):
        flag = cli_flag(f)
        if s.kind is bool:
            argv, want = [flag if not f.default else "--no-" + flag[2:]], not f.default
        elif s.kind is str:
            want = next(c for c in s.choices if c != f.default)
            argv = [flag, want]
        else:
            want = s.kind(s.range[1])
            argv = [flag, str(want)]
        cfg = cli._config(cli.build_parser().parse_args(["m.yaml", *argv]), movingai=False)
        assert getattr(cfg, f.name) == want, (flag, want)


def test_the_flags_issue_20_found_missing():
    args = cli.build_parser().parse_args([
        "m.map", "--landmarks", "4", "--map-kind", "costmap", "--cost-weight", "3.5",
        "--lethal-cost", "90", "--occupied-threshold", "50", "--max-collision-fixes", "3"])
    cfg = cli._config(args, movingai=True)
    assert (cfg.landmarks, cfg.map_kind, cfg.cost_weight, cfg.lethal_cost,
            cfg.occupied_threshold, cfg.max_collision_fixes) == (4, "costmap", 3.5, 90, 50, 3)


def test_cli_defaults_are_the_configurations():
    """One default per field: the CLI's are PlannerConfig's (its time limit was 30 s, the
    planner's 5 s), except the robot radius on a Moving AI map (cells: 0)."""
    parse = cli.build_parser().parse_args
    assert cli._config(parse(["m.yaml"]), movingai=False) == PlannerConfig()
    assert cli._config(parse(["m.map"]), movingai=True) == PlannerConfig(robot_radius_m=0.0)
    assert cli._config(parse(["m.map", "--robot-radius", "1"]), movingai=True).robot_radius_m == 1
    assert cli._config(parse(["m.yaml", "--unknown-is-free"]), False).unknown_is_obstacle is False
