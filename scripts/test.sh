#!/usr/bin/env bash
# Set up (first run only) and run the whole test suite plus the linter.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
. scripts/bootstrap.sh
ruff check formation_env baselines agents tests benchmarks
python -m pytest "$@"
