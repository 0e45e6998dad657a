#!/usr/bin/env bash
# Sets up ./.venv (first run) and runs the main job on the bundled map: map publisher, planner
# node and goal sender; prints a summary and writes out/demo.png. Extra arguments go to the demo.
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
exec python -m biastar_ms_ros.demo "$@"
