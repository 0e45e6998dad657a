# Sourced by scripts/demo.sh and scripts/test.sh: creates ./.venv (ignored by git) on first
# use, installs the pinned requirements into it when they change and this package (editable)
# once, builds the Nav2 interfaces (interfaces/, when their definitions change), activates it,
# and keeps DDS traffic on loopback. pip's output goes to .venv/pip.log and the interface
# build's to .venv/interfaces-build.log; each is shown only when its step fails.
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
PIP_LOG="$VENV/pip.log"
# pip, quietly: its output to $PIP_LOG, shown (the tail) only when it fails.
pip_logged() {
  echo "\$ pip $*" >>"$PIP_LOG"
  if ! "$VENV/bin/python" -m pip --disable-pip-version-check "$@" >>"$PIP_LOG" 2>&1; then
    tail -n 60 "$PIP_LOG" >&2
    echo "[biastar] pip $* failed; full output: $PIP_LOG" >&2
    return 1
  fi
}
stamp="$VENV/.requirements.sha256"
want="$(cat "${REQ_FILES[@]}" | sha256sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[biastar] installing pinned requirements (first run takes about a minute)" >&2
  : >"$PIP_LOG"
  pip_logged install --upgrade pip
  pip_logged install -r "$REPO_ROOT/requirements-dev.txt"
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
  pip_logged install --no-deps -e "$REPO_ROOT"
  echo "$REPO_ROOT" > "$editable_stamp"
fi
# The Nav2 interfaces (nav2_msgs, tf2_msgs; PyPI has neither): built into the venv from
# interfaces/ when their definitions or build tools change, not at all where a sourced ROS
# install has them, skipped with one line where no C compiler or Python headers are found.
# A failed build is reported (with its log) and the rest goes on without the Nav2 interface.
if [ -f "$REPO_ROOT/interfaces/build.py" ]; then
  "$VENV/bin/python" "$REPO_ROOT/interfaces/build.py" \
    || echo "[biastar] going on without the Nav2 interfaces" >&2
fi
# shellcheck disable=SC1091
source "$VENV/bin/activate"
export PYTHONPATH="$REPO_ROOT${PYTHONPATH:+:$PYTHONPATH}"
# DDS must stay on this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 100 ))}"
export MPLBACKEND=Agg
cd "$REPO_ROOT"
