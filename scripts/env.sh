# Sourced by scripts/demo.sh and scripts/test.sh: creates ./.venv (ignored by git) on first
# use, installs the pinned requirements into it when they change and this package (editable)
# once, activates it, and keeps DDS traffic on loopback.
set -euo pipefail
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$REPO_ROOT/.venv"
REQ_FILES=("$REPO_ROOT/requirements.txt" "$REPO_ROOT/requirements-bench.txt" "$REPO_ROOT/requirements-dev.txt")

# Interpreter: $PYTHON if set; else the distribution's /usr/bin/python3 (what an apt install of
# ROS uses, and built with PGO + LTO: the search loops run ~25 % faster on Debian 12's 3.11.2
# than on a default pyenv build, see benchmarks/bench_search.py) when it is 3.11-3.13 and can
# make a venv; else python3 on PATH.
pick_python() {
  if [ -n "${PYTHON:-}" ]; then echo "$PYTHON"; return; fi
  if [ -x /usr/bin/python3 ] && /usr/bin/python3 -c \
      'import sys, ensurepip, venv; sys.exit(not (3, 11) <= sys.version_info[:2] <= (3, 13))' \
      2>/dev/null; then
    echo /usr/bin/python3; return
  fi
  echo python3
}
PYTHON_BIN="$(pick_python)"
BASE_ID="$("$PYTHON_BIN" -c 'import sys; print(sys.executable, sys.version.split()[0])')"
if [ -x "$VENV/bin/python" ] && [ "$(cat "$VENV/.base-python" 2>/dev/null)" != "$BASE_ID" ]; then
  echo "[biastar] $VENV was made by another interpreter; recreating it with $BASE_ID" >&2
  rm -rf "$VENV"
fi
if [ ! -x "$VENV/bin/python" ]; then
  echo "[biastar] creating virtual environment in $VENV ($BASE_ID)" >&2
  "$PYTHON_BIN" -m venv "$VENV"
  echo "$BASE_ID" > "$VENV/.base-python"
fi
stamp="$VENV/.requirements.sha256"
want="$(cat "${REQ_FILES[@]}" | sha256sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[biastar] installing pinned requirements (first run takes about a minute)" >&2
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade pip >&2
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$REPO_ROOT/requirements-dev.txt" >&2
  echo "$want" > "$stamp"
fi
# The package itself, editable (the console scripts README names: planner, map_publisher,
# goal_sender, biastar-plan, biastar-demo, biastar-bench), once per checkout: redone only when
# this checkout's root is not the one installed or a script is missing. A .venv that is a
# symlink belongs to the checkout it points into (helper worktrees share one): left alone.
# Imports still come from this checkout first: PYTHONPATH (below) precedes site-packages.
editable_stamp="$VENV/.editable-root"
if [ ! -L "$VENV" ] && { [ "$(cat "$editable_stamp" 2>/dev/null)" != "$REPO_ROOT" ] \
    || [ ! -x "$VENV/bin/biastar-plan" ]; }; then
  echo "[biastar] installing biastar_ms_ros (editable) from $REPO_ROOT" >&2
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
    -e "$REPO_ROOT" >&2
  echo "$REPO_ROOT" > "$editable_stamp"
fi
# shellcheck disable=SC1091
source "$VENV/bin/activate"
export PYTHONPATH="$REPO_ROOT${PYTHONPATH:+:$PYTHONPATH}"
# DDS must stay on this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 100 ))}"
export MPLBACKEND=Agg
cd "$REPO_ROOT"
