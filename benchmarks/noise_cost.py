"""What the sensor noise costs at N formations: the normal generators alone, and the
batched env's step per scenario with each generator.

    python benchmarks/noise_cost.py [--num-envs 4096] [--steps 200] [--layer residual]

* normals: one step's sensor noise, (N, 15) standard normals from the counter-based RNG
  (3 robots x [x, y, psi, u, w]): the hash of their uniforms alone, Box-Muller (the
  default: ``sim.kernels.uniform_batch`` of 30 lanes + ``box_muller``) and the opt-in
  ziggurat (``ziggurat_batch``); ms per draw, the 10th percentile of 15 windows.
* steps: ms per ``make_vec_env(N).step`` (random actions, auto-resets and infos included)
  on paper (no noise, fixed plan), test_noise (noise), test_trajectories (random paths)
  and train (all of it), with each ``noise_method``; the median of 5 windows.

The machine is shared: compare the rows of one run, not absolute times across runs.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from formation_env.envs.sb3 import make_vec_env
from formation_env.sim import kernels

SCENARIOS = ("paper", "test_noise", "test_trajectories", "train")


def _ms(fn: Callable[[], object], reps: int, windows: int = 15, pct: float = 10.0) -> float:
    fn()  # compiled / warm
    times = []
    for _ in range(windows):
        start = time.perf_counter()
        for _ in range(reps):
            fn()
        times.append((time.perf_counter() - start) / reps * 1e3)
    return float(np.percentile(times, pct))


def normals(n: int) -> dict[str, float]:
    """ms per (n, 15) draw: hashing only, Box-Muller, ziggurat."""
    seeds = np.arange(n, dtype=np.uint64)
    episode, step = np.zeros(n, np.uint64), np.ones(n, np.uint64)
    stream = np.uint64(3)
    u, z = np.empty((n, 30)), np.empty((n, 15))

    def box_muller() -> None:
        kernels.uniform_batch(seeds, episode, step, stream, u)
        kernels.box_muller(u, z)

    reps = max(1, 200_000 // n)
    return {"hash_30_lanes": _ms(lambda: kernels.uniform_batch(seeds, episode, step, stream, u), reps),
            "box_muller": _ms(box_muller, reps),
            "ziggurat": _ms(lambda: kernels.ziggurat_batch(seeds, episode, step, stream, z), reps)}


def step_ms(n: int, steps: int, layer: str, scenario: str, noise: str) -> float:
    """Median ms per VecEnv step over 5 windows of ``steps`` steps."""
    venv = make_vec_env(n, action_layer=layer, scenario=scenario, noise_method=noise)
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    pool = [rng.uniform(-1, 1, (3 * n, 2)).astype(np.float32) for _ in range(8)]
    for i in range(20):
        venv.step(pool[i % 8])
    times = []
    for _ in range(5):
        start = time.perf_counter()
        for i in range(steps):
            venv.step(pool[i % 8])
        times.append((time.perf_counter() - start) / steps * 1e3)
    venv.close()
    return statistics.median(times)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--steps", type=int, default=200, help="steps per timing window")
    p.add_argument("--layer", default="residual", choices=("velocity", "compensation", "residual"))
    args = p.parse_args(argv)
    n = args.num_envs
    draw = normals(n)
    print(f"one step's sensor noise at N = {n} ({15 * n:,} normals), ms: "
          + ", ".join(f"{k} {v:.3f}" for k, v in draw.items()))
    print(f"\nms per make_vec_env({n}) step, {args.layer} layer (median of 5 windows of {args.steps})")
    print(f"  {'scenario':<18} {'box-muller':>11} {'ziggurat':>9}")
    for scenario in SCENARIOS:
        row = [step_ms(n, args.steps, args.layer, scenario, m) for m in ("box-muller", "ziggurat")]
        print(f"  {scenario:<18} {row[0]:>11.2f} {row[1]:>9.2f}", flush=True)


if __name__ == "__main__":
    main()
