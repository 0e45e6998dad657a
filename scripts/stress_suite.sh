#!/usr/bin/env bash
# Flakiness count (issue 24): ROUNDS rounds of two whole test suites at once, each in a
# checkout of its own (bash scripts/test.sh -q in both, started together), so every test runs
# on a machine loaded by the other suite. Prints one line per round (failures of each side,
# the failed tests) and a summary; keeps every log. Exit code: 0 when no round failed.
#
#   bash scripts/stress_suite.sh [ROUNDS] [-- extra pytest arguments]     # ROUNDS: 20
#
# Environment:
#   STRESS_DIR   where the two checkouts (stress-a, stress-b) and the logs (stress-logs/<date>)
#                go; default: beside this checkout (so ../shared/maps resolves as here).
#   STRESS_REF   the commit to test (default: HEAD of this checkout; uncommitted changes are
#                not tested). The checkouts are `git clone --shared` of this repository,
#                detached at that commit, with this checkout's .venv linked in.
# A pair takes ~10 min on 2 cores: 20 rounds are ~3.5 h. Each checkout compiles its own numba
# cache once before round 1 (not counted).
set -euo pipefail
ROUNDS="${1:-20}"
[ $# -gt 0 ] && shift
[ "${1:-}" = "--" ] && shift
case "$ROUNDS" in ''|*[!0-9]*) echo "usage: $0 [ROUNDS] [-- pytest args]" >&2; exit 2;; esac
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BASE="${STRESS_DIR:-$(dirname "$REPO")}"
REF="$(git -C "$REPO" rev-parse --verify "${STRESS_REF:-HEAD}^{commit}")"
VENV="$(readlink -f "$REPO/.venv")"
[ -x "$VENV/bin/python" ] || { echo "no .venv in $REPO: run scripts/test.sh there once" >&2; exit 2; }
LOGS="$BASE/stress-logs/$(date -u +%Y%m%dT%H%M%SZ)"
mkdir -p "$LOGS"
if [ -d "$(dirname "$REPO")/shared/maps" ] && [ -z "${BIASTAR_SHARED_MAPS:-}" ]; then
  export BIASTAR_SHARED_MAPS="$(dirname "$REPO")/shared/maps"  # real maps, read in place
fi

for side in a b; do
  dir="$BASE/stress-$side"
  if [ ! -e "$dir/.git" ]; then
    git clone -q --shared --no-checkout "$REPO" "$dir"
  fi
  git -C "$dir" checkout -q --force --detach "$REF"
  git -C "$dir" clean -q -fdx -e .venv -e .hypothesis -e __pycache__  # keeps numba's cache
  ln -sfn "$VENV" "$dir/.venv"
done
echo "stress: $ROUNDS rounds of 2 concurrent suites at $(git -C "$REPO" log -1 --format='%h %s' "$REF" | cut -c1-70)"
echo "stress: checkouts $BASE/stress-{a,b}, logs $LOGS"
for side in a b; do  # compile / load each checkout's kernels once (not counted)
  (cd "$BASE/stress-$side" && bash scripts/test.sh -q -p no:cacheprovider \
      test/test_import_cycles.py >"$LOGS/warm-$side.log" 2>&1) &
done
wait

failed_rounds=0
total=0
: >"$LOGS/failures.txt"
for round in $(seq 1 "$ROUNDS"); do
  tag="$(printf 'round-%02d' "$round")"
  start=$(date +%s)
  for side in a b; do
    (cd "$BASE/stress-$side" && set +e; bash scripts/test.sh -q -p no:cacheprovider "$@" \
        >"$LOGS/$tag-$side.log" 2>&1; echo $? >"$LOGS/$tag-$side.rc") &
  done
  wait
  line="$tag ($(( $(date +%s) - start )) s, load $(cut -d' ' -f1-3 /proc/loadavg)):"
  bad=0
  for side in a b; do
    log="$LOGS/$tag-$side.log"
    rc="$(cat "$LOGS/$tag-$side.rc")"
    n="$(grep -cE '^(FAILED|ERROR) ' "$log" || true)"
    [ "$rc" != 0 ] && [ "$n" = 0 ] && n=1  # e.g. a crash or a collection error
    grep -E '^(FAILED|ERROR) ' "$log" | sed "s/^/$tag-$side /" >>"$LOGS/failures.txt" || true
    line="$line $side: $n failed ($(tail -n 1 "$log" | tr -d '=' | sed 's/^ *//'))"
    bad=$(( bad + n ))
  done
  echo "$line"
  total=$(( total + bad ))
  [ "$bad" -gt 0 ] && failed_rounds=$(( failed_rounds + 1 ))
done
echo "stress: $failed_rounds of $ROUNDS rounds had failures; $total failures in all ($LOGS)"
if [ -s "$LOGS/failures.txt" ]; then
  echo "stress: failures per test:"
  sed -E 's/^[^ ]+ (FAILED|ERROR) ([^ ]+).*/\2/' "$LOGS/failures.txt" | sort | uniq -c | sort -rn
fi
[ "$failed_rounds" = 0 ]
