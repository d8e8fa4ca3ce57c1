"""The compiled partial reset against the numpy one, in one process (issue 12).

    python benchmarks/restart_ab.py [--layer velocity ...] [--num-envs 4096] [--windows 25]
        [--scenario train]

``make_vec_env(N, scenario=...)`` under random actions; windows of 60 steps alternate
between the compiled reset (kernels.restart_random for random plans, kernels.restart_fixed
for fixed ones such as ``paper``) and the numpy path it replaces (the same numbers,
tested), and the median of the per-window ratios compiled / numpy is printed per layer.
Alternating in one process cancels most of a shared machine's drift, which separate runs
(env_throughput.py) do not.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from formation_env.envs.sb3 import make_vec_env


def ab(layer: str, n: int, windows: int, steps: int = 60, scenario: str = "train"
       ) -> tuple[float, float, float]:
    """(median ms per step with the numpy reset, with the compiled one, median ratio)."""
    venv = make_vec_env(n, scenario=scenario, action_layer=layer)
    venv.seed(0)
    venv.reset()
    core = venv.core
    compiled = core._restart_compiled
    use = [False]
    core._restart_compiled = lambda idx, full=False: use[0] and compiled(idx, full)
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, (3 * n, 2)).astype(np.float32) for _ in range(8)]
    for flag in (False, True):  # warm both paths up (compilation, caches)
        use[0] = flag
        for i in range(100):
            venv.step(actions[i % 8])
    ms: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(windows):
        for flag in (False, True):
            use[0] = flag
            start = time.perf_counter()
            for i in range(steps):
                venv.step(actions[i % 8])
            ms[flag].append((time.perf_counter() - start) / steps * 1e3)
    a, b = np.array(ms[False]), np.array(ms[True])
    return float(np.median(a)), float(np.median(b)), float(np.median(b / a))


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--layer", action="append", choices=("velocity", "compensation", "residual"))
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--windows", type=int, default=25)
    p.add_argument("--scenario", default="train")
    args = p.parse_args(argv)
    print(f"{args.scenario}, N = {args.num_envs}: ms per step (medians of {args.windows} windows each)")
    for layer in args.layer or ["velocity", "compensation", "residual"]:
        numpy_ms, compiled_ms, ratio = ab(layer, args.num_envs, args.windows, scenario=args.scenario)
        print(f"  {layer:<13} numpy reset {numpy_ms:6.3f}  compiled {compiled_ms:6.3f}  "
              f"ratio {ratio:.3f}", flush=True)


if __name__ == "__main__":
    main()
