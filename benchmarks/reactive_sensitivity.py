"""How much the reactive planner's results depend on its settings (the env's choices; the
paper gives none): the obstacle suite's success rate, minimum clearance and deviation
from the plan, for the defaults and one change at a time.

    python benchmarks/reactive_sensitivity.py [--seeds 20]

Each row is ``agents.obstacle_suite.obstacle_rollout`` of the reactive planner (residual
layer, zero residual: adaptive compensation) on the four obstacle scenarios, the
benchmark's seeds 10**6 + k. Deterministic: the same numbers on every run.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from agents.evaluation import Method
from agents.obstacle_suite import SUITE, obstacle_rollout
from formation_env.online import ReactivePlanner

#: (label, overrides of ReactivePlanner's defaults)
VARIANTS = (
    ("defaults", {}),
    ("margin 0.05 m", {"margin": 0.05}),
    ("margin 0.2 m", {"margin": 0.2}),
    ("offset_rate 0.1 m/s", {"offset_rate": 0.1}),
    ("offset_acc 0.05 m/s^2", {"offset_acc": 0.05}),
    ("samples_ahead 10 (5 s)", {"samples_ahead": 10}),
    ("w_blend 0.2 (narrow sooner than detour)", {"w_blend": 0.2}),
    ("omega 2 rad/s", {"omega": 2.0}),
)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=20)
    args = p.parse_args()
    defaults = ReactivePlanner()
    print("| setting | " + " | ".join(SUITE) + " |  (each: success, min clearance [m], deviation P [m s])")
    print("|---|" + "---|" * len(SUITE))
    for label, overrides in VARIANTS:
        settings = dataclasses.replace(defaults, **overrides)
        method = Method("reactive", {"action_layer": "residual", "online_planner": "reactive",
                                     "reactive_planner": settings})
        cells = []
        for sc in SUITE:
            r = obstacle_rollout(method, sc, args.seeds)
            cells.append(f"{np.mean(r['success']):.0%}, {np.nanmin(r['min_clearance']):.3f}, "
                         f"{np.nanmean(r['deviation_P']):.2f}")
        print(f"| {label} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
