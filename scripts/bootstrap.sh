#!/usr/bin/env bash
# Create .venv (once) and install formation-env with its test extras into it.
# Sourced by scripts/run.sh and scripts/test.sh; reinstalls only when pyproject.toml changed.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
. .venv/bin/activate
stamp=.venv/.formation-env-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  python -m pip install -q --upgrade pip
  # torch first, pinned: 2.13.0 is a CPU wheel on this machine's disk (seconds to install).
  # An open `torch` requirement with no torch present can pull a multi-GB CUDA build.
  python -m pip install -q "torch==2.13.0"
  # zoo and video: the optional rl-zoo3 and RecordVideo tests run instead of skipping (~7 s more)
  python -m pip install -q -e ".[test,zoo,video]"
  echo "$want" > "$stamp"
fi
