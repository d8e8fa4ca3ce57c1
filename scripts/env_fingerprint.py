"""A fingerprint of the env's numbers: sha256 of the observations and rewards of a fixed
workload (16 formations, 150 steps of fixed random actions, every finished formation
restarted), per scenario and action layer. Two trees that print the same fingerprint on one
machine step the same bits; run it before and after a change that must not change numbers
(a refactor, a faster kernel):

    python scripts/env_fingerprint.py                       # this tree
    PYTHONPATH=/path/to/other/tree python scripts/env_fingerprint.py

libm and CPU differences between machines may change the last bits: compare on one machine.
"""

from __future__ import annotations

import argparse
import hashlib

import numpy as np

from formation_env.envs.core import FormationCore

SCENARIOS = ("paper", "train", "test_noise", "corridor")
LAYERS = ("velocity", "residual")


def fingerprint(scenarios: tuple[str, ...] = SCENARIOS, layers: tuple[str, ...] = LAYERS,
                full_resets: bool = False) -> str:
    """The sha256 (hex) of the workload; ``full_resets``: one formation, each finished episode
    followed by a full seedless reset (parallel_env's and the Gymnasium env's path) instead of
    16 formations' partial ones."""
    h = hashlib.sha256()
    n = 1 if full_resets else 16
    for scenario in scenarios:
        for layer in layers:
            core = FormationCore(n, scenario=scenario, action_layer=layer, max_cycles=60)
            core.reset(seed=7)
            rng = np.random.default_rng(1)
            for _ in range(150):
                core.advance(rng.uniform(-1, 1, (n, 3, 2)) * 0.3)
                h.update(core.obs.tobytes())
                h.update(core.outputs.reward.tobytes())
                done = core.outputs.terminated | core.outputs.truncated
                if done.any():  # the auto-reset path (compiled where it applies)
                    core.restart(indices=None if full_resets else np.flatnonzero(done))
                    h.update(core.obs.tobytes())
    return h.hexdigest()


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenario", action="append", help=f"repeatable (default: {', '.join(SCENARIOS)})")
    p.add_argument("--layer", action="append", help=f"repeatable (default: {', '.join(LAYERS)})")
    p.add_argument("--full-resets", action="store_true",
                   help="one formation and full seedless resets (the N = 1 faces' path)")
    args = p.parse_args(argv)
    print(fingerprint(tuple(args.scenario or SCENARIOS), tuple(args.layer or LAYERS), args.full_resets))


if __name__ == "__main__":
    main()
