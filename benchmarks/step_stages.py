"""Where a batched env step goes: the step kernel's stages timed cumulatively.

    python benchmarks/step_stages.py [--num-envs 4096] [--layer residual] [--scenario train ...]

Compiles a copy of ``formation_env.envs.kernels.env_step`` that runs its stages (the same
inline functions, in the same order) up to stage S, for S = 0 (allocation only) to 9 (the
whole step), and times each on the env's own records with random actions: a stage's cost
is the difference to the one before (the 20th percentile of 15 windows of 10 calls). The
state moves on with every call (episodes are not reset here), so this profiles the
kernel, not the VecEnv: resets and infos come on top (``env_throughput.py``).
The machine is shared: compare the stages of one run.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from formation_env.envs import kernels as K
from formation_env.envs.sb3 import make_vec_env

STAGES = ("alloc", "apply_action", "integrate", "measure", "plan", "online", "control", "compensate",
          "observe", "reward_done")


@numba.njit(error_model=K.env_step.targetoptions["error_model"])  # the step kernel's own
def _upto(S, active, action, obs, records, lo, hi):  # pragma: no cover - compiled
    cfg, robots, plans = records.config, records.robots, records.plans
    ctrl, comp, sig, out = records.control, records.compensation, records.signals, records.outputs
    world = records.world
    m, per = hi - lo, robots.state.shape[2]
    w = K._Work(np.empty(m, np.bool_), np.empty((m, per)), np.empty((m, per)), np.empty((m, 4)), np.empty(m),
                np.empty(m), np.zeros(m, np.bool_))
    if S >= 1:
        K._apply_action(lo, hi, action, cfg, robots, sig, ctrl, comp)
    if S >= 2:
        K._integrate(lo, hi, cfg, robots, sig)
    if S >= 3:
        K._measure(lo, hi, True, active, cfg, robots, sig, out, w)
    if S >= 4:
        K._plan(lo, hi, True, active, cfg, plans, robots, sig, w)
    if S >= 5 and world.counts.shape[0] != 0:
        K._online(lo, hi, True, active, cfg, plans, world, robots, sig, w)
    if S >= 6:
        K._control(lo, hi, True, active, cfg, ctrl, robots, sig, w)
    if S >= 7:
        K._compensate(lo, hi, True, active, cfg, comp, sig)
    if S >= 8:
        K._observe(lo, hi, True, active, obs, cfg, robots, sig, w)
        if cfg.obs_extra >= 0:
            K._observe_world(lo, hi, True, active, obs, cfg, world, sig, w)
    if S >= 9:
        K._reward_done(lo, hi, cfg, robots, sig, out, world, w)
    return 0


def step_args(n: int, layer: str, scenario: str) -> tuple:
    """``env_step``'s arguments for a step of n fresh formations with random actions (the env's
    own records: calls move its state on)."""
    env = make_vec_env(n, scenario=scenario, action_layer=layer)
    env.seed(0)
    env.reset()
    core = env.core
    core._sync_records()
    action = np.random.default_rng(0).uniform(-1, 1, (n, 3, 2))
    return (True, core._everyone, action, core._frame, core._records, 0, n)


def stages(n: int, layer: str, scenario: str) -> list[float]:
    """ms of each stage (STAGES' order) of one step of n formations."""
    args = step_args(n, layer, scenario)[1:]
    times: dict[int, list[float]] = {s: [] for s in range(len(STAGES))}
    for s in times:
        _upto(s, *args)
    for _ in range(15):
        for s in times:
            start = time.perf_counter()
            for _ in range(10):
                _upto(s, *args)
            times[s].append((time.perf_counter() - start) / 10 * 1e3)
    totals = [float(np.percentile(times[s], 20)) for s in times]
    return [totals[0]] + [b - a for a, b in zip(totals, totals[1:], strict=False)]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--layer", default="residual", choices=("velocity", "compensation", "residual"))
    p.add_argument("--scenario", action="append", help="repeatable (default: paper, train)")
    args = p.parse_args(argv)
    print(f"ms per stage of one step, {args.layer} layer, N = {args.num_envs}")
    print(f"  {'scenario':<18} {'total':>6}  " + " ".join(f"{s:>12}" for s in STAGES))
    for scenario in args.scenario or ["paper", "train"]:
        ms = stages(args.num_envs, args.layer, scenario)
        print(f"  {scenario:<18} {sum(ms):6.2f}  " + " ".join(f"{v:12.2f}" for v in ms), flush=True)


if __name__ == "__main__":
    main()
