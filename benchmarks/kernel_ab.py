"""The env step kernel under numba's two error models, timed side by side in one process.

    python benchmarks/kernel_ab.py [--layer compensation] [--scenario train] [--rounds 60]

Compiles ``formation_env.envs.kernels.env_step`` twice from its source, with
``error_model="python"`` (a zero divisor raises) and ``"numpy"`` (IEEE: what the env step
ships with, ``jit(ieee_division=True)``), and times both on one env's records in
alternating windows of 10 calls (the order swapped every round), so both see the same
machine load: the ratio is the median of the per-round ratios, with its quartiles. The
state moves on with every call (no resets): this times the kernel, not the VecEnv
(``env_throughput.py``). Compiling both takes ~2 min.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np
from step_stages import step_args  # (benchmarks/ is on sys.path when run as a script)

from formation_env.envs import kernels as K


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--layer", default="compensation", choices=("velocity", "compensation", "residual"))
    p.add_argument("--scenario", default="train")
    p.add_argument("--rounds", type=int, default=60)
    a = p.parse_args(argv)
    args = step_args(a.num_envs, a.layer, a.scenario)
    kernels = {m: numba.njit(nogil=True, error_model=m)(K.env_step.py_func) for m in ("python", "numpy")}
    for kernel in kernels.values():
        kernel(*args)  # compile
    ms: dict[str, list[float]] = {m: [] for m in kernels}
    for r in range(a.rounds):
        for m in (("python", "numpy") if r % 2 == 0 else ("numpy", "python")):
            start = time.perf_counter()
            for _ in range(10):
                kernels[m](*args)
            ms[m].append((time.perf_counter() - start) / 10 * 1e3)
    ratios = np.array(ms["python"]) / np.array(ms["numpy"])
    print(f"env_step, {a.layer} layer, {a.scenario}, N = {a.num_envs}, {a.rounds} alternating rounds:")
    for m in kernels:
        print(f"  error_model={m!r:9} median {np.median(ms[m]):.3f} ms per call")
    q1, q3 = np.percentile(ratios, [25, 75])
    print(f"  python / numpy: {np.median(ratios):.3f}x (quartiles {q1:.3f}-{q3:.3f})")


if __name__ == "__main__":
    main()
