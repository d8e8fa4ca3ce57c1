#!/usr/bin/env bash
# Create the venv (once) and install formation-env with its extras into it.
# Sourced by scripts/run.sh and scripts/test.sh (.venv; test, zoo, video extras) and by
# scripts/test_ray.sh (VENV=.venv-ray EXTRAS=test,ray); reinstalls only when pyproject.toml
# or the extras changed.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
venv=${VENV:-.venv}
# zoo and video: the optional rl-zoo3 and RecordVideo tests run instead of skipping (~7 s more)
extras=${EXTRAS:-test,zoo,video}
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
. "$venv/bin/activate"
stamp=$venv/.formation-env-installed
want="$(sha256sum pyproject.toml | cut -d' ' -f1) $extras"
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  python -m pip install -q --upgrade pip
  # torch first, pinned: 2.13.0 is a CPU wheel on this machine's disk (seconds to install).
  # An open `torch` requirement with no torch present can pull a multi-GB CUDA build.
  python -m pip install -q "torch==2.13.0"
  python -m pip install -q -e ".[$extras]"
  echo "$want" > "$stamp"
fi
