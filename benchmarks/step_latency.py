"""Latency of one env step at N = 1: FormationCore.advance (the compiled step and the
core's Python, no face), per scenario and action layer, in microseconds.

The N = 1 figures of env_throughput.py go through PettingZoo's dict API and swing by
+-30 % on a shared machine; this times the core alone and reports a low percentile of
many short windows, which is what changes when the step's call overhead changes.
Compare two trees side by side, e.g. the commit before a change in a worktree:

    git worktree add /tmp/before <commit>
    PYTHONPATH=/tmp/before python benchmarks/step_latency.py    # alternate with:
    python benchmarks/step_latency.py
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

try:
    from formation_env.envs.core import FormationCore
except ImportError:  # the flat layout of 0.1 (a tree before the packages)
    from formation_env.core import FormationCore


def latency(scenario: str, layer: str, windows: int, steps: int, percentile: float) -> float:
    """us per FormationCore.advance at N = 1 (the ``percentile`` of ``windows`` windows)."""
    core = FormationCore(1, scenario, action_layer=layer, max_cycles=10**9)
    core.reset(seed=0)
    action = np.zeros((1, 3, 2))
    for _ in range(200):  # warm caches and branch predictors
        core.advance(action)
    times = []
    for _ in range(windows):
        start = time.perf_counter()
        for _ in range(steps):
            core.advance(action)
        times.append((time.perf_counter() - start) / steps)
    return float(np.percentile(times, percentile) * 1e6)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenario", action="append", help="repeatable; default paper and train")
    p.add_argument("--windows", type=int, default=300)
    p.add_argument("--steps", type=int, default=50, help="steps per window")
    p.add_argument("--percentile", type=float, default=10.0)
    p.add_argument("--json", help="also write the figures here")
    args = p.parse_args()
    out = {}
    for scenario in args.scenario or ["paper", "train"]:
        for layer in ("velocity", "compensation", "residual"):
            us = latency(scenario, layer, args.windows, args.steps, args.percentile)
            out[f"{scenario}/{layer}"] = us
            print(f"{scenario:>12} {layer:<13} {us:7.1f} us/step")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
