"""Compile (and cache) every kernel ahead of use: ``formation-env warmup``.

A cold first use compiles the kernels for ~50 s (once per machine and source version, see
:mod:`formation_env._jit`); four SubprocVecEnv workers on a cold cache each wait for it.
Running this once (after install, in CI, before spawning workers) moves that wait here.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["warmup"]


def warmup() -> float:
    """Run every compiled path once: each action layer's env step and reset (the residual
    one runs the adaptive compensator), random and fixed plans, noise, partial resets, and
    the geometry, planning, simulator and obstacle numpy APIs (formation_env's kernels; the
    baselines' own are compiled by ``reproduce``). Returns the seconds it took (~0.5 s when cached)."""
    from formation_env import geometry
    from formation_env.compensation.compensators import CompensatorGains, regressor
    from formation_env.control.law import robot_velocities
    from formation_env.envs.core import ACTION_LAYERS, FormationCore
    from formation_env.envs.scenarios import Scenario
    from formation_env.obstacles import Obstacles
    from formation_env.planning import ClusterPlan, make_plan, waypoint_trajectory
    from formation_env.sim import rng
    from formation_env.sim.simulator import BatchSimulator

    start = time.perf_counter()
    fig8 = Scenario.from_trajectory("warmup", waypoint_trajectory(
        np.linspace(0.0, 20.0, 5), np.c_[np.sin(np.linspace(0.0, np.pi, 5)), np.linspace(0.0, 4.0, 5)]))
    for layer in ACTION_LAYERS:
        for scenario in ("paper", "train", fig8):  # analytic, random and tabulated plans
            core = FormationCore(2, scenario=scenario, action_layer=layer)
            core.reset(seed=0)
            core.step(np.zeros((2, 3, 2)))
            core.reset(indices=[1])
    robots = FormationCore(2, scenario="test_robots")  # robot sets: their own episode starts
    robots.reset(seed=0)
    robots.reset(indices=[1])
    cluster = FormationCore(2, scenario="train", num_robots=4)  # R > 3: the followers' numpy blend
    cluster.reset(seed=0)
    cluster.step(np.zeros((2, 4, 2)))
    cluster.reset(indices=[1])
    plan = make_plan("paper")  # the numpy APIs have batch kernels of their own
    q = plan(0.0)[0]
    plan.path.evaluate(0.0)
    x = geometry.inverse(q)
    geometry.forward(x)
    geometry.jacobian(x)
    geometry.inverse_jacobian(q)
    shape4 = geometry.regular_polygon(4, 1.0)
    q4 = ClusterPlan.constant(plan, shape4)(0.0)[0]  # the R-robot plan and its eq. 6 -> eq. 2 chain
    robot_velocities(q4, np.zeros_like(q4), np.zeros((1, 4)), np.full(4, 0.2))
    sim = BatchSimulator(1)
    sim.reset(np.column_stack([x.reshape(3, 2), np.zeros(3)]))
    sim.step(np.zeros((1, 3, 2)))
    gains = CompensatorGains()
    gains.saturated_error(np.zeros((1, 3, 2)))
    regressor(np.zeros((1, 3, 2)), np.zeros((1, 3, 2)), np.zeros((1, 3, 2)), gains)
    counters = np.zeros(1, np.uint64)
    rng.normal(counters, counters, 0, 0, 2)
    rng.ziggurat_normal(counters, counters, 0, 0, 2)
    obstacles = Obstacles(circles=[[1.0, 0.0, 0.5]], segments=[[0.0, 1.0, 1.0, 1.0]])
    obstacles.nearest(np.zeros(2))
    obstacles.lidar(np.zeros(3), 4, 5.0)
    obstacles.nearest_k(np.zeros(3), 2)
    return time.perf_counter() - start
