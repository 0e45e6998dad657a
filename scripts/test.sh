#!/usr/bin/env bash
# Sets up ./.venv (first run) and runs the whole test suite. Extra arguments go to pytest.
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
exec python -m pytest "$@"
