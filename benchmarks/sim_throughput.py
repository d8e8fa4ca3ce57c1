"""Simulator throughput: env-steps/s of BatchSimulator against a bare numpy loop.

One env-step = all 3 robots of one formation advance one control period Ts = 0.1 s
(RK4, the simulator's substeps, zero-order hold). The bare loop is the same physics
(eq. 1 + eq. 8, same RK4 and actuator clipping) written inline on preallocated arrays
with no API around it, in float64 and in float32 (numpy's float32 trig is vectorised on
these CPUs, float64's is not): the floor our batched core is measured against. Peers (mpe2,
VMAS, from benchmarks/peers.py) run in the same process when installed.

    python benchmarks/sim_throughput.py [--seconds 1.0] [--sizes 1 64 4096 65536] [--peers]

Machines are shared and noisy: the figures are medians of several windows, and the
ratios (measured back to back) are what to quote.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from formation_env import BatchSimulator, RobotParams  # noqa: E402


def bare_numpy_rate(n: int, seconds: float, dtype: type, substeps: int = 4, repeats: int = 5) -> float:
    """Env-steps/s of the same physics written as a bare loop (no validation, no events)."""
    th = RobotParams().theta.astype(dtype)
    c1, c3, c4 = 1 / th[:, 0], th[:, 2] / th[:, 0], th[:, 3] / th[:, 0]
    c2, c5, c6 = 1 / th[:, 1], th[:, 4] / th[:, 1], th[:, 5] / th[:, 1]
    a = dtype(0.2)
    umax, wmax, dumax, dwmax = 0.75, 1.745, 0.3, 1.745
    x = np.zeros((n, 3), dtype)
    y, psi, u, w = x.copy(), x.copy(), x.copy(), x.copy()
    ur, wr = np.full((n, 3), 0.4, dtype), np.full((n, 3), 0.5, dtype)
    h = dtype(0.1 / substeps)

    def f(p, uu, ww):
        cs, sn = np.cos(p), np.sin(p)
        du = np.clip(c3 * ww * ww - c4 * uu + c1 * ur, -dumax, dumax)
        dw = np.clip(-c5 * uu * ww - c6 * ww + c2 * wr, -dwmax, dwmax)
        du = np.where(((uu >= umax) & (du > 0)) | ((uu <= -umax) & (du < 0)), 0, du)
        dw = np.where(((ww >= wmax) & (dw > 0)) | ((ww <= -wmax) & (dw < 0)), 0, dw)
        return uu * cs - a * ww * sn, uu * sn + a * ww * cs, ww, du, dw

    def step():
        nonlocal x, y, psi, u, w
        for _ in range(substeps):
            k1 = f(psi, u, w)
            k2 = f(psi + h / 2 * k1[2], u + h / 2 * k1[3], w + h / 2 * k1[4])
            k3 = f(psi + h / 2 * k2[2], u + h / 2 * k2[3], w + h / 2 * k2[4])
            k4 = f(psi + h * k3[2], u + h * k3[3], w + h * k3[4])
            x = x + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            y = y + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            psi = psi + h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
            u = np.clip(u + h / 6 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3]), -umax, umax)
            w = np.clip(w + h / 6 * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4]), -wmax, wmax)
        psi = (psi + np.pi) % (2 * np.pi) - np.pi
        return n

    return _median_rate(step, seconds, repeats)


def simulator_rate(n: int, seconds: float, repeats: int = 5) -> float:
    """Env-steps/s of BatchSimulator.step with a constant (N, 3, 2) input."""
    sim = BatchSimulator(n)
    sim.reset(np.array([[0, 0.6, 0], [-0.5, -0.3, 0], [0.5, -0.3, 0]]), seed=0)
    v_ref = np.tile(np.array([0.4, 0.5]), (n, 3, 1))

    def step():
        sim.step(v_ref)
        return n

    return _median_rate(step, seconds, repeats)


def _median_rate(step, seconds: float, repeats: int) -> float:
    """Median env-steps/s over ``repeats`` windows (peers.py's window timer), after one warm-up call."""
    from peers import _windows

    step()  # warm-up
    return statistics.median(_windows(step, seconds, repeats))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="timing per figure [s]")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 4096, 65536])
    parser.add_argument("--peers", action="store_true", help="also time mpe2 and VMAS")
    args = parser.parse_args()
    print("RK4 4 substeps, Ts = 0.1 s; median env-steps/s (sim/bare > 1: we are faster)")
    print(f"{'N':>7} {'BatchSimulator':>15} {'bare np f64':>12} {'bare np f32':>12} "
          f"{'sim/f64':>8} {'sim/f32':>8}")
    for n in args.sizes:
        sim = simulator_rate(n, args.seconds)
        b64 = bare_numpy_rate(n, args.seconds, np.float64)
        b32 = bare_numpy_rate(n, args.seconds, np.float32)
        print(f"{n:>7} {sim:>15,.0f} {b64:>12,.0f} {b32:>12,.0f} {sim / b64:>8.1f} {sim / b32:>8.1f}")
    if args.peers:
        import peers

        print(f"peer mpe2 simple_spread_v3 (N=1): {peers.mpe2_simple_spread_steps_per_sec(3.0):,.0f}")
        print("peer VMAS navigation (N=4096, 1 thread): "
              f"{peers.vmas_navigation_steps_per_sec(4096, 3.0, threads=1):,.0f}")


if __name__ == "__main__":
    main()
