"""The ROS-native route: colcon builds the package into a workspace where ``ros2 run`` and
``get_package_share_directory`` find everything, and an installed executable starts from there."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PKG = "biastar_ms_ros"
SCRIPTS = ("planner", "managed_planner", "map_publisher", "goal_sender", "biastar-plan")


def test_package_xml_declares_the_dependencies():
    root = ET.parse(REPO / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == PKG
    exec_deps = {e.text for e in root.findall("exec_depend")}
    for dep in ("rclpy", "nav_msgs", "geometry_msgs", "trajectory_msgs", "visualization_msgs",
                "std_msgs", "python3-numpy", "python3-scipy", "python3-osqp-pip", "nav2_msgs",
                "tf2_ros", "tf2_msgs"):
        assert dep in exec_deps, dep
    assert "python3-pytest" in {e.text for e in root.findall("test_depend")}
    assert root.find("export/build_type").text == "ament_python"
    assert (REPO / "resource" / PKG).is_file()


#: package.xml keys that are ROS packages (released in rosdistro's jazzy/distribution.yaml)
#: and system keys defined by rosdistro's rosdep/python.yaml, both checked at ros/rosdistro
#: commit 8468e88c (2026-08-22). python3-osqp-pip is not there: our rosdep file defines it.
ROS_PACKAGES = {"rclpy", "std_msgs", "nav_msgs", "geometry_msgs", "trajectory_msgs",
                "visualization_msgs", "diagnostic_msgs", "builtin_interfaces", "lifecycle_msgs",
                "ament_index_python", "launch", "launch_ros", "nav2_msgs", "tf2_ros", "tf2_msgs"}
UPSTREAM_ROSDEP_KEYS = {"python3-numpy", "python3-scipy", "python3-yaml", "python3-numba",
                        "python3-matplotlib", "python3-pytest", "python3-hypothesis"}


def test_every_dependency_key_resolves_upstream_or_in_our_rosdep_file():
    import yaml

    root = ET.parse(REPO / "package.xml").getroot()
    keys = {e.text for tag in ("depend", "exec_depend", "build_depend", "test_depend")
            for e in root.findall(tag)}
    ours = yaml.safe_load((REPO / "rosdep" / "biastar_ms_ros.yaml").read_text())
    assert keys - ROS_PACKAGES - UPSTREAM_ROSDEP_KEYS == set(ours) == {"python3-osqp-pip"}
    for os_name in ("ubuntu", "debian"):
        assert ours["python3-osqp-pip"][os_name] == {"pip": {"packages": ["osqp"]}}


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory) -> Path:
    colcon = shutil.which("colcon") or str(Path(sys.executable).with_name("colcon"))
    ws = tmp_path_factory.mktemp("ws")
    src = ws / "src" / PKG
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "install", "log", "out", "__pycache__", "*.egg-info",
        ".pytest_cache", ".hypothesis", "docs"))
    # Timeouts here are bounds on a hang, not timings: two suites on two loaded cores make a
    # build, an import or a fresh numba compile several times slower than on a quiet machine.
    proc = subprocess.run([colcon, "build", "--base-paths", "src"], cwd=ws, capture_output=True,
                          text=True, timeout=1200)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return ws / "install"


def test_colcon_installs_marker_share_files_and_executables(colcon_install):
    prefix = colcon_install / PKG
    assert (prefix / "share/ament_index/resource_index/packages" / PKG).is_file()
    assert (prefix / "share" / PKG / "package.xml").is_file()
    assert (prefix / "share" / PKG / "config" / "planner.yaml").is_file()
    assert (prefix / "share" / PKG / "launch" / "planner.launch.py").is_file()
    assert (prefix / "share" / PKG / "config" / "nav2_planner_server.yaml").is_file()
    assert (prefix / "share" / PKG / "launch" / "nav2_planner.launch.py").is_file()
    assert (prefix / "share" / PKG / "rviz" / "biastar.rviz").is_file()
    for script in SCRIPTS:
        exe = prefix / "lib" / PKG / script
        assert exe.is_file() and os.access(exe, os.X_OK), script


def _installed_env(install: Path) -> dict[str, str]:
    """What ``source install/local_setup.bash`` gives, without the source tree on the path."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    site = next((install / PKG / "lib").glob("python3*/site-packages"))
    env["PYTHONPATH"] = str(site)
    env["AMENT_PREFIX_PATH"] = str(install / PKG)
    return env


def test_share_directory_is_found_and_executable_runs_from_install(colcon_install, tmp_path):
    env = _installed_env(colcon_install)
    code = ("from ament_index_python.packages import get_package_share_directory as g;"
            "import biastar_ms_ros; print(g('biastar_ms_ros')); print(biastar_ms_ros.__file__)")
    proc = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    share, module = proc.stdout.split()
    assert Path(share) == colcon_install / PKG / "share" / PKG
    assert str(colcon_install) in module  # imported from the install space, not the source

    # A kernel compiles and runs from the install space (its numba cache goes beside the
    # installed module, or to numba's user-wide cache where that is read-only).
    code = ("from biastar_ms_ros.planning.grid import world_cell as f;"
            "print(f(0.55, 0.25, 0.0, 0.0, 1.0, 0.0, 0.1, 0.0, 10, 10), len(f.signatures))")
    proc = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["(2,", "5)", "1"], proc.stdout

    # The installed entry point plans on the installed demo map. Its kernels run as Python
    # (NUMBA_DISABLE_JIT): compiling every kernel of the pipeline afresh for the install
    # space's copies took 70-140 s of CI, and the same source is compiled and run by the rest
    # of the suite; what this checks is the console script, the data files and the imports.
    exe = colcon_install / PKG / "lib" / PKG / "biastar-plan"
    demo_map = next((colcon_install / PKG / "lib").glob(
        "python3*/site-packages/biastar_ms_ros/data/maps/demo.yaml"))
    proc = subprocess.run([str(exe), str(demo_map), "--start", "0.3", "0.3", "--goal", "1.7",
                           "1.7", "--json", "--no-trajectory", "--robot-radius", "0.05"],
                          env=dict(env, NUMBA_DISABLE_JIT="1"), cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert '"status": "ok"' in proc.stdout, proc.stdout

    exe = colcon_install / PKG / "lib" / PKG / "planner"
    proc = subprocess.run([str(exe), "--help"], env=env, cwd=tmp_path, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr


# ============================================================================ RViz, launch
def _rviz_topics(node) -> list[tuple[str, str, dict]]:
    """(where, topic, qos) of every display and tool with a topic, walking the YAML."""
    found = []

    def walk(obj, where):
        if isinstance(obj, dict):
            if isinstance(obj.get("Topic"), dict):
                found.append((where + "/" + str(obj.get("Class")), obj["Topic"]["Value"],
                              obj["Topic"]))
            for k, v in obj.items():
                walk(v, f"{where}/{k}")
        elif isinstance(obj, list):
            for i, v in enumerate(obj):
                walk(v, f"{where}[{i}]")
    walk(node, "")
    return found


def test_rviz_config_topics_are_the_nodes_topics():
    import yaml

    from biastar_ms_ros.ros.parameters import PARAMETERS
    from biastar_ms_ros.ros.planner_node import OUTPUT_TOPICS

    cfg = yaml.safe_load((REPO / "rviz" / "biastar.rviz").read_text())
    vm = cfg["Visualization Manager"]
    assert vm["Global Options"]["Fixed Frame"] == "map"
    params = {p.name: p.default for p in PARAMETERS}
    inputs = {params["map_topic"]: "map", params["goal_topic"]: "goal",
              params["initialpose_topic"]: "initialpose"}
    latched = {params["map_topic"], *OUTPUT_TOPICS.values()}
    topics = _rviz_topics(cfg)
    by_topic = {t.lstrip("/"): (where, qos) for where, t, qos in topics}
    assert len(by_topic) == len(topics), "a topic shown twice"
    for topic, (where, qos) in by_topic.items():
        assert topic in inputs or topic in OUTPUT_TOPICS.values(), (where, topic)
        if topic in latched:  # the node publishes these transient_local: RViz must ask so
            assert qos["Durability Policy"] == "Transient Local", where
            assert qos["Reliability Policy"] == "Reliable", where
    # Everything the issue asks for is there.
    want = {params["map_topic"], params["goal_topic"], params["initialpose_topic"],
            OUTPUT_TOPICS["raw"], OUTPUT_TOPICS["critical"], OUTPUT_TOPICS["smoothed"],
            OUTPUT_TOPICS["markers"]}
    assert want <= set(by_topic)
    classes = {where.split("/rviz_default_plugins/")[-1]: t.lstrip("/")
               for where, t, _ in topics}
    assert classes["SetGoal"] == params["goal_topic"]
    assert classes["SetInitialPose"] == params["initialpose_topic"]
    colours = [d["Color"] for d in vm["Displays"] if d["Class"] == "rviz_default_plugins/Path"]
    assert len(colours) == 3 and len(set(colours)) == 3  # three paths, distinct colours


def test_launch_file_parses_and_declares_its_arguments():
    """Runs everywhere (no launch import): the file is valid Python and declares the
    arguments README documents."""
    import ast

    tree = ast.parse((REPO / "launch" / "planner.launch.py").read_text())
    declared = {n.args[0].value for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, "attr", "") == "DeclareLaunchArgument"}
    assert declared == {"map", "managed", "autostart", "params_file", "costmap", "rviz"}


def test_launch_file_description():
    pytest.importorskip("launch_ros", reason="launch_ros is not installed here (no ROS "
                        "launch packages on this machine); the launch file is checked where "
                        "it is importable")
    import importlib.util

    from launch.actions import DeclareLaunchArgument

    spec = importlib.util.spec_from_file_location("planner_launch",
                                                  REPO / "launch" / "planner.launch.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    desc = mod.generate_launch_description()
    args = {a.name: a for a in desc.entities if isinstance(a, DeclareLaunchArgument)}
    assert {"map", "managed", "params_file", "rviz", "costmap", "autostart"} <= set(args)
    assert args["params_file"].default_value[0].text.endswith("config/planner.yaml")
    executables = {getattr(e, "node_executable", None) for e in desc.entities}
    assert {"map_publisher", "planner", "managed_planner", "rviz2"} <= executables


# ============================================================================ Nav2 planner server
def _launch_calls(path: Path) -> tuple[set[str], list]:
    import ast

    tree = ast.parse(path.read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
    declared = {n.args[0].value for n in calls
                if getattr(n.func, "attr", "") == "DeclareLaunchArgument"}
    return declared, calls


def test_nav2_launch_file_runs_the_managed_node_as_planner_server():
    """By its AST (no launch import): the lifecycle node is managed_planner named
    planner_server, with the installed nav2_planner_server.yaml by default."""
    import ast

    declared, calls = _launch_calls(REPO / "launch" / "nav2_planner.launch.py")
    assert declared == {"params_file", "namespace", "use_sim_time", "autostart"}
    nodes = [c for c in calls if getattr(c.func, "attr", "") in ("Node", "LifecycleNode")]
    assert len(nodes) == 1 and nodes[0].func.attr == "LifecycleNode"
    kw = {k.arg: k.value for k in nodes[0].keywords}
    assert ast.literal_eval(kw["name"]) == "planner_server"
    assert ast.literal_eval(kw["executable"]) == "managed_planner"
    defaults = {c.args[0].value: c for c in calls
                if getattr(c.func, "attr", "") == "DeclareLaunchArgument"}
    default = {k.arg: k.value for k in defaults["params_file"].keywords}["default_value"]
    assert "nav2_planner_server.yaml" in ast.unparse(default)
    autostart = {k.arg: k.value for k in defaults["autostart"].keywords}["default_value"]
    assert ast.literal_eval(autostart) == "false"  # Nav2's lifecycle_manager does it


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


#: Parameters of the Nav2 interface (issue 21), beside the planning ones of parameter_table().
NAV2_SERVER_PARAMETERS = {"planner_ids", "global_frame", "robot_base_frame",
                          "transform_tolerance"}


def test_nav2_config_is_valid_for_every_planner_id():
    """config/nav2_planner_server.yaml: top key planner_server, the global costmap as a costmap,
    GridBased (Nav2's default id) and the paper's pipeline; every key a parameter of the node;
    each id's overrides on top of the base make a configuration PlannerConfig accepts."""
    import yaml

    from biastar_ms_ros.ros.parameters import parameter_table, problems

    cfg = yaml.safe_load((REPO / "config" / "nav2_planner_server.yaml").read_text())
    assert list(cfg) == ["planner_server"]
    flat = _flatten(cfg["planner_server"]["ros__parameters"])
    table = {name: default for name, default, _ in parameter_table()}
    ids = flat["planner_ids"]
    assert ids[0] == "GridBased" and len(ids) == len(set(ids)) >= 2
    assert flat["map_topic"] == "global_costmap/costmap" and flat["map_kind"] == "costmap"
    assert flat["global_frame"] == "map" and flat["robot_base_frame"] == "base_link"
    base = {k: v for k, v in flat.items() if "." not in k}
    assert set(base) <= set(table) | NAV2_SERVER_PARAMETERS, set(base) - set(table)
    overrides = {i: {k.split(".", 1)[1]: v for k, v in flat.items() if k.startswith(i + ".")}
                 for i in ids}
    assert {k.split(".", 1)[0] for k in flat if "." in k} == set(ids)  # no stray sections
    assert overrides["GridBased"]["algorithm"] == "auto"  # cost-aware on a costmap, no set-up
    assert any(o.get("algorithm") == "optimized" and o.get("critical_method") == "paper"
               for o in overrides.values())  # the paper's pipeline
    for pid, over in overrides.items():
        assert set(over) <= set(table), (pid, set(over) - set(table))
        values = {**table, **{k: v for k, v in base.items() if k in table}, **over}
        assert problems(values) == [], (pid, problems(values))


def test_nav2_launch_file_description():
    pytest.importorskip("launch_ros", reason="launch_ros is not installed here (no ROS "
                        "launch packages on this machine); the launch file is checked where "
                        "it is importable")
    import importlib.util

    from launch.actions import DeclareLaunchArgument
    from launch_ros.actions import LifecycleNode

    spec = importlib.util.spec_from_file_location("nav2_planner_launch",
                                                  REPO / "launch" / "nav2_planner.launch.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    desc = mod.generate_launch_description()
    args = {a.name: a for a in desc.entities if isinstance(a, DeclareLaunchArgument)}
    assert set(args) == {"params_file", "namespace", "use_sim_time", "autostart"}
    assert args["params_file"].default_value[0].text.endswith("config/nav2_planner_server.yaml")
    nodes = [e for e in desc.entities if isinstance(e, LifecycleNode)]
    assert len(nodes) == 1 and nodes[0].node_executable == "managed_planner"
