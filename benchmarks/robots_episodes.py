"""How long episodes of R robots last on a scenario, per polygon labelling and side.

    python benchmarks/robots_episodes.py [--robots 6 12 24] [--sides 1.0 0.5] [--scenario train]
        [--formations 64] [--steps 600]

``make_vec_env(formations, num_robots=R, formation_shape=regular_polygon(R, r, spread=...))``
at the residual layer with a zero residual (the adaptive baseline), seeded 0, for ``steps``
steps: the episodes that ended (auto-reset), their median length and how many were
terminated (collision, divergence, degenerate) rather than truncated. ``spread`` False labels
R1's neighbours R2, R3 (a flat leading triangle at large R), True the vertices a third of
the way round (the env's default). Deterministic.
"""

from __future__ import annotations

import argparse

import numpy as np

from formation_env import geometry
from formation_env.envs.sb3 import make_vec_env


def episodes(robots: int, side: float, spread: bool, scenario: str, formations: int, steps: int) -> dict:
    shape = geometry.regular_polygon(robots, side / 2.0 / np.sin(np.pi / robots), spread=spread)
    venv = make_vec_env(formations, num_robots=robots, scenario=scenario, action_layer="residual",
                        formation_shape=shape)
    venv.seed(0)
    venv.reset()
    lengths, terminated = [], 0
    for _ in range(steps):
        _, _, done, infos = venv.step(np.zeros((formations * robots, 2), np.float32))
        for j in np.flatnonzero(done)[::robots]:  # one slot per formation
            lengths.append(infos[j]["episode"]["l"])
            terminated += int(not infos[j]["TimeLimit.truncated"])
    return {"ended": len(lengths), "median_length": float(np.median(lengths)) if lengths else None,
            "terminated": terminated}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--robots", type=int, nargs="+", default=[6, 12, 24])
    p.add_argument("--sides", type=float, nargs="+", default=[1.0])
    p.add_argument("--scenario", default="train")
    p.add_argument("--formations", type=int, default=64)
    p.add_argument("--steps", type=int, default=600)
    args = p.parse_args(argv)
    print(f"scenario {args.scenario}, {args.formations} formations x {args.steps} steps, zero residual")
    print(f"{'R':>3} {'side':>5} {'triangle':<11} {'ended':>6} {'median length':>14} {'terminated':>11}")
    for r in args.robots:
        for side in args.sides:
            for spread in (False, True):
                e = episodes(r, side, spread, args.scenario, args.formations, args.steps)
                label = "spread" if spread else "neighbours"
                print(f"{r:>3} {side:>5.2f} {label:<11} {e['ended']:>6} {e['median_length']!s:>14} "
                      f"{e['terminated']:>11}", flush=True)


if __name__ == "__main__":
    main()
