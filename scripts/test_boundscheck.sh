#!/usr/bin/env bash
# Sets up ./.venv (first run) and runs the property, search (incl. JPS), critical node (incl.
# the compiled theta sweeps),
# visibility, segment and grid
# tests against the compiled kernels with numba's bounds checks on (NUMBA_BOUNDSCHECK=1): an
# out-of-range index in a kernel raises IndexError instead of corrupting memory. numba's cache
# index does not key on that flag (numba 0.68 caching._index_key: signature, target, bytecode),
# so this pass compiles into a cache directory of its own instead of loading (or overwriting)
# the unchecked kernels. Extra arguments go to pytest.
set -euo pipefail
boundscheck_cache="$(mktemp -d)"
trap 'rm -rf "$boundscheck_cache"' EXIT
NUMBA_BOUNDSCHECK=1 NUMBA_CACHE_DIR="$boundscheck_cache" \
  bash "$(dirname "${BASH_SOURCE[0]}")/test.sh" -q -p no:cacheprovider test/planning/test_properties.py \
  test/planning/search/test_search.py test/planning/search/test_jps.py \
  test/planning/test_critical_nodes.py test/planning/test_theta_compiled.py \
  test/planning/test_visibility.py test/planning/test_segments.py test/planning/test_grid.py \
  test/planning/test_inflation.py \
  test/planning/test_labels.py test/planning/test_clearance.py "$@"
