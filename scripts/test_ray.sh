#!/usr/bin/env bash
# The ray extra's tests (train --backend rllib, formation-env sweep) in their own venv,
# .venv-ray: ray 2.61 pins gymnasium 1.2.2 where the base install takes 1.4, so the env's
# API tests (PettingZoo, Gymnasium and SB3 checkers: tests/test_envs.py) run again against
# that gymnasium beside the Ray tests.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
VENV=.venv-ray EXTRAS=test,ray . scripts/bootstrap.sh
python -m pytest tests/test_rllib.py tests/test_sweep.py tests/test_envs.py "$@"
