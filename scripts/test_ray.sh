#!/usr/bin/env bash
# The ray extra's tests (train --backend rllib, formation-env sweep) in their own venv,
# .venv-ray: ray 2.61 pins gymnasium 1.2.2 where the base install takes 1.4, so the env's
# API tests (PettingZoo, Gymnasium and SB3 checkers: tests/test_envs.py) run again against
# that gymnasium beside the Ray tests. Reinstalls only when pyproject.toml changed.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
if [ ! -x .venv-ray/bin/python ]; then
  python3 -m venv .venv-ray
fi
. .venv-ray/bin/activate
stamp=.venv-ray/.formation-env-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  python -m pip install -q --upgrade pip
  # torch first, pinned (the CPU wheel on this machine's disk), as scripts/bootstrap.sh
  python -m pip install -q "torch==2.13.0"
  python -m pip install -q -e ".[test,ray]"
  echo "$want" > "$stamp"
fi
python -m pytest tests/test_rllib.py tests/test_sweep.py tests/test_envs.py "$@"
