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
                "std_msgs", "python3-numpy", "python3-scipy", "python3-osqp-pip"):
        assert dep in exec_deps, dep
    assert "python3-pytest" in {e.text for e in root.findall("test_depend")}
    assert root.find("export/build_type").text == "ament_python"
    assert (REPO / "resource" / PKG).is_file()


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory) -> Path:
    colcon = shutil.which("colcon") or str(Path(sys.executable).with_name("colcon"))
    ws = tmp_path_factory.mktemp("ws")
    src = ws / "src" / PKG
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "install", "log", "out", "__pycache__", "*.egg-info",
        ".pytest_cache", ".hypothesis", "docs"))
    proc = subprocess.run([colcon, "build", "--base-paths", "src"], cwd=ws, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return ws / "install"


def test_colcon_installs_marker_share_files_and_executables(colcon_install):
    prefix = colcon_install / PKG
    assert (prefix / "share/ament_index/resource_index/packages" / PKG).is_file()
    assert (prefix / "share" / PKG / "package.xml").is_file()
    assert (prefix / "share" / PKG / "config" / "planner.yaml").is_file()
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
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    share, module = proc.stdout.split()
    assert Path(share) == colcon_install / PKG / "share" / PKG
    assert str(colcon_install) in module  # imported from the install space, not the source

    exe = colcon_install / PKG / "lib" / PKG / "biastar-plan"
    demo_map = next((colcon_install / PKG / "lib").glob(
        "python3*/site-packages/biastar_ms_ros/data/maps/demo.yaml"))
    proc = subprocess.run([str(exe), str(demo_map), "--start", "0.3", "0.3", "--goal", "1.7",
                           "1.7", "--json", "--no-trajectory", "--robot-radius", "0.05"],
                          env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert '"status": "ok"' in proc.stdout, proc.stdout

    exe = colcon_install / PKG / "lib" / PKG / "planner"
    proc = subprocess.run([str(exe), "--help"], env=env, cwd=tmp_path, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
