"""Your own task: a figure-eight with a shape change, run by the paper's controller.

    python examples/custom_trajectory.py [--method adaptive] [--seeds 0]

The desired formation trajectory is a closed C1 spline through 13 waypoints of a
lemniscate of Gerono (x = 3 sin(wt), y = 1.5 sin(2wt) [m], period 60 s), heading along the
path, and the shape [pF, qF, betaF] goes from the paper's [1 m, 1 m, pi/3] to a flat
[0.75 m, 1.5 m, pi/6] over 15..20 s and back over 35..40 s (quintic smoothsteps). It becomes
a scenario (tabulated on the 0.1 s control grid, validated), the env runs it in its compiled
step, and the paper's multi-layer controller (adaptive compensation from 40 %-wrong
estimates, ``baselines.policy.BaselinePolicy``) drives the robots through the velocity
layer. Prints Table I's indexes (IAE = sum Ts ||e||) for the nominal robots and, with
``--seeds N``, the mean over N formations with theta +-40 %.
"""

from __future__ import annotations

import argparse

import numpy as np

import formation_env
from baselines.policy import BaselinePolicy
from formation_env.envs.scenarios import Scenario
from formation_env.planning import waypoint_trajectory
from formation_env.sim.simulator import Randomization

PERIOD = 60.0  # [s]


def figure_eight() -> Scenario:
    """The task: waypoints every 5 s on the lemniscate, the shape keyframes, 60 s."""
    w = 2.0 * np.pi / PERIOD
    t = np.linspace(0.0, PERIOD, 13)
    points = np.stack([3.0 * np.sin(w * t), 1.5 * np.sin(2.0 * w * t)], axis=1)
    wide, flat = (1.0, 1.0, np.pi / 3), (0.75, 1.5, np.pi / 6)
    fn = waypoint_trajectory(t, points, closed=True, shape_times=[0.0, 15.0, 20.0, 35.0, 40.0],
                             shapes=[wide, wide, flat, flat, wide])
    return Scenario.from_trajectory("figure_eight", fn)  # duration: fn.duration = 60 s


def run(scenario: Scenario, method: str, seed: int = 0) -> dict[str, float]:
    """One episode of the baseline ``method`` ("none", "fixed", "adaptive"); its indexes."""
    env = formation_env.parallel_env(scenario=scenario, action_layer="velocity")
    env.reset(seed=seed)
    policy = BaselinePolicy(env.core, method)
    policy.reset()
    while env.agents:
        _, _, _, _, infos = env.step(policy.parallel_actions())
    return infos["robot_0"]["episode_metrics"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--method", choices=["none", "fixed", "adaptive"], default="adaptive")
    p.add_argument("--seeds", type=int, default=0, help="also run N formations with theta +-40 %%")
    args = p.parse_args()
    scenario = figure_eight()
    m = run(scenario, args.method)
    print(f"figure-eight, {args.method} compensation, nominal robots: IAE_P = {m['IAE_P']:.3f}, "
          f"IAE_S = {m['IAE_S']:.3f} (ITAE_P = {m['ITAE_P']:.2f}, ITAE_S = {m['ITAE_S']:.2f})")
    if args.seeds > 0:
        randomized = scenario.replace(name="figure_eight_theta", randomization=Randomization(theta_scale=0.4))
        runs = [run(randomized, args.method, seed) for seed in range(args.seeds)]
        iae_p, iae_s = (np.mean([r[k] for r in runs]) for k in ("IAE_P", "IAE_S"))
        print(f"theta +-40 %, mean of {args.seeds} seeds: IAE_P = {iae_p:.3f}, IAE_S = {iae_s:.3f}")


if __name__ == "__main__":
    main()
