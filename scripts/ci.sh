#!/usr/bin/env bash
# What CI (.ci/run) runs: the README's test commands on a clean checkout: the whole suite and,
# beside it on the second core, the property and kernel tests again with numba's bounds
# checks on. The two share only the venv, which is set up (once) before either starts; the
# bounds-checked pass compiles into a numba cache of its own, touches no ROS and prints its
# output after the suite's. Fails when either fails.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
bash -c 'source scripts/env.sh'  # the venv, the pinned requirements, the Nav2 interfaces
boundscheck_log="$(mktemp)"
trap 'rm -f "$boundscheck_log"' EXIT
bash scripts/test_boundscheck.sh >"$boundscheck_log" 2>&1 &
boundscheck_pid=$!
suite_rc=0
bash scripts/test.sh || suite_rc=$?
boundscheck_rc=0
wait "$boundscheck_pid" || boundscheck_rc=$?
echo "==== bash scripts/test_boundscheck.sh (ran beside the suite) ===="
cat "$boundscheck_log"
echo "suite exit $suite_rc, bounds-checked pass exit $boundscheck_rc"
[ "$suite_rc" -eq 0 ] && [ "$boundscheck_rc" -eq 0 ]
