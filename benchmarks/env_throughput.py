"""Environment throughput, side by side with the peers in one run.

    python benchmarks/env_throughput.py [--seconds 2] [--num-envs 4096] [--no-peers]

* single env: ``formation_env.parallel_env`` steps/s (one step = all 3 agents act once,
  dict API included, auto-reset on episode end) against mpe2 ``simple_spread_v3``
  (3 agents, the same loop); random actions drawn up front for both;
* batched: ``formation_env.sb3.make_vec_env(N)`` env-steps/s (one env-step = one formation
  of 3 robots advances Ts; the VecEnv does 3 N robot slots) against VMAS ``navigation``
  (3 agents, CPU, 1 torch thread, same N; ours is single-threaded too), random actions
  drawn up front for both. Peers: ``pip install mpe2 vmas`` (bench extras).

Figures are medians over several windows; quote the ratios, measured back to back.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from sim_throughput import _median_rate  # noqa: E402

import formation_env  # noqa: E402
from formation_env.sb3 import make_vec_env  # noqa: E402

_POOL = 64  # random action sets sampled up front and cycled through, as for the peers


def parallel_rate(seconds: float, layer: str) -> float:
    env = formation_env.parallel_env(action_layer=layer)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.possible_agents}
            for _ in range(_POOL)]
    count = 0

    def step() -> int:
        nonlocal count
        if not env.agents:
            env.reset()
        env.step(pool[count % _POOL])
        count += 1
        return 1

    return _median_rate(step, seconds, 5)


def vec_rate(n: int, seconds: float, layer: str) -> float:
    venv = make_vec_env(n, action_layer=layer)
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, (3 * n, 2)).astype(np.float32) for _ in range(8)]
    count = 0

    def step() -> int:
        nonlocal count
        venv.step(pool[count % len(pool)])  # auto-resets every 600 steps, as in training
        count += 1
        return n

    return _median_rate(step, seconds, 5)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--no-peers", action="store_true")
    args = p.parse_args()
    mpe = vmas = None
    if not args.no_peers:
        import peers

        mpe = peers.mpe2_simple_spread_steps_per_sec(args.seconds)
        vmas = peers.vmas_navigation_steps_per_sec(args.num_envs, args.seconds, threads=1)
    print("median steps/s (ratio to the peer measured in the same run)")
    for layer in ("velocity", "compensation", "residual"):
        r1 = parallel_rate(args.seconds, layer)
        rn = vec_rate(args.num_envs, args.seconds, layer)
        s1 = f" ({r1 / mpe:.2f}x mpe2 {mpe:,.0f})" if mpe else ""
        sn = f" ({rn / vmas:.2f}x VMAS {vmas:,.0f})" if vmas else ""
        print(f"  {layer:<13} parallel_env N=1: {r1:>9,.0f}{s1}   make_vec_env N={args.num_envs}: "
              f"{rn:>11,.0f} env-steps/s{sn}")


if __name__ == "__main__":
    main()
