"""A policy trained with ``--num-robots R`` against the adaptive baseline on the same R robots.

    python benchmarks/robots_policy.py runs/r6/best_model.zip [--seeds 20] [--scenario train ...]

``formation-env benchmark``'s baselines are 3-robot ones (it refuses methods of different
robot counts); this runs the zip (its sidecar gives the layer and R) and the adaptive
compensator under a zero residual at that R on the test seeds, and prints IAE_P + IAE_S of
both and the per-seed paired differences (mean and 95 % interval).
"""

from __future__ import annotations

import argparse

import numpy as np

from agents.evaluation import TEST_SEED0, Method, load_method, paired_differences, rollout

SCENARIOS = ("train", "test_noise", "test_theta", "test_payload", "paper")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("policy")
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--scenario", action="append", help=f"repeatable (default: {', '.join(SCENARIOS)})")
    args = p.parse_args(argv)
    policy = load_method(args.policy, "policy")
    robots = policy.env_kwargs.get("num_robots", 3)
    base = Method("adaptive", {"action_layer": "residual", "residual_base": "adaptive", "num_robots": robots})
    print(f"{args.policy}: {robots} robots, {args.seeds} test seeds from {TEST_SEED0}")
    print(f"{'scenario':<14} {'policy':>8} {'adaptive':>9}  paired difference IAE_P, IAE_S [m s] "
          "(mean +- 95 %)")
    for sc in args.scenario or SCENARIOS:
        a = rollout(policy, sc, args.seeds, TEST_SEED0)
        b = rollout(base, sc, args.seeds, TEST_SEED0)
        d = paired_differences(a, b)
        total = [float(np.mean(r["IAE_P"]) + np.mean(r["IAE_S"])) for r in (a, b)]
        print(f"{sc:<14} {total[0]:>8.3f} {total[1]:>9.3f}  "
              f"{d['IAE_P']['mean']:+.3f} +- {d['IAE_P']['ci95']:.3f}, {d['IAE_S']['mean']:+.3f} +- "
              f"{d['IAE_S']['ci95']:.3f}")


if __name__ == "__main__":
    main()
