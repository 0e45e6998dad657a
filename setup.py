"""ament_python build of biastar_ms_ros (colcon build; also plain pip)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "biastar_ms_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["data/maps/*.yaml", "data/maps/*.pgm"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/rviz", glob("rviz/*.rviz")),
        (f"share/{PACKAGE}/maps", glob(f"{PACKAGE}/data/maps/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="biastar_ms_ros developers",
    maintainer_email="dev@biastar-ms-ros.invalid",
    description="BiA*-MS global planner: optimized bidirectional A*, critical nodes, minimum snap.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "planner = biastar_ms_ros.ros.planner_node:main",
            "managed_planner = biastar_ms_ros.ros.managed_planner:main",
            "map_publisher = biastar_ms_ros.ros.map_publisher:main",
            "goal_sender = biastar_ms_ros.ros.goal_sender:main",
            "biastar-plan = biastar_ms_ros.cli:main",
            "biastar-costmap = biastar_ms_ros.map_tools:costmap_main",
            "biastar-demo = biastar_ms_ros.demo:main",
            "biastar-bench = biastar_ms_ros.bench.__main__:main",
        ],
    },
)
