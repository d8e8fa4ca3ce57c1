"""Every reset path of FormationCore starts the episode its counters name: full seedless
resets (parallel_env's and the Gymnasium env's, N = 1), partial ones (the VecEnv's), seeded
ones, compiled or numpy, plan table re-planned in place or made anew. The truth is the
scenario's own plan for (seed, episode), drawn outside the core, and the simulator's start
recomputed from it."""

from __future__ import annotations

from unittest import mock

import numpy as np
import pytest

from formation_env import geometry
from formation_env.envs.core import FormationCore
from formation_env.envs.scenarios import get_scenario
from formation_env.planning import PlanTable

TIMES = (0.0, 3.7, 11.3)


def _check_plans(core: FormationCore) -> None:
    """The core's plan of every formation is its scenario's for its (seed, episode)."""
    ep, scen = core.sim._ep, core.scenario
    scene = scen.make_scene(ep.seed, ep.episode, dt=core.dt)
    truth = scen.make_plan(ep.seed, ep.episode, dt=core.dt) if scene is None else scene.plan
    for t in TIMES:
        q, rate = core.plan(np.full(core.n, t))
        want, want_rate = truth(np.full(core.n, t))
        # the path (xF, yF, psiF) always; the triangle's shape too at R = 3 (R > 3 holds its own)
        cols = 6 if core.num_robots == 3 else 3
        np.testing.assert_array_equal(q[:, :cols], want[:, :cols])
        np.testing.assert_array_equal(rate[:, :cols], want_rate[:, :cols])


def _episodes(core: FormationCore, partial: bool, rounds: int = 4, on_reset=None) -> list[np.ndarray]:
    """``rounds`` episodes of 7 steps after a seeded reset, each ended by a reset (all
    formations: full, or partial of every index); checks the plans after each (and calls
    ``on_reset(core)``); returns the observations after each reset."""
    core.reset(seed=5)
    obs, rng = [], np.random.default_rng(0)
    for k in range(rounds + 1):
        if k:
            for _ in range(7):
                core.advance(rng.uniform(-1, 1, (core.n, core.num_robots, 2)) * 0.3)
            core.restart(indices=np.arange(core.n) if partial else None)
        _check_plans(core)
        if on_reset is not None:
            on_reset(core)
        obs.append(core.obs.copy())
    return obs


@pytest.mark.parametrize("num_robots", [3, 4])
@pytest.mark.parametrize("scenario", ["paper", "train", "test_robots", "test_trajectories", "corridor"])
def test_every_reset_starts_the_episode_its_counters_name(scenario: str, num_robots: int) -> None:
    if num_robots > 3 and scenario in ("test_trajectories", "corridor", "test_robots"):
        pytest.skip("tabulated plans, obstacle scenes and the robot sets are 3-robot only")
    for n, partial in ((1, False), (3, False), (3, True)):
        core = FormationCore(n, scenario=scenario, action_layer="compensation", num_robots=num_robots)
        plans: list[np.ndarray] = []

        def record(c: FormationCore, plans: list = plans) -> None:
            plans.append(c.plan(np.full(c.n, 5.0))[0])

        _episodes(core, partial, on_reset=record)
        assert np.all(core.sim._ep.episode == 4)  # each reset started the formation's next episode
        if get_scenario(scenario).is_random_plan:  # and the core's plans of consecutive ones differ
            assert all(not np.array_equal(a, b) for a, b in zip(plans[:-1], plans[1:], strict=True))


@pytest.mark.parametrize("scenario", ["paper", "train", "test_robots"])
def test_a_full_reset_equals_a_partial_reset_of_every_formation(scenario: str) -> None:
    """The full path (plan table in place, compiled restart where it applies, a fixed plan's
    start reused) and the partial numpy path give the same episodes to the bit."""
    full = _episodes(FormationCore(1, scenario=scenario, action_layer="residual"), partial=False)
    core = FormationCore(1, scenario=scenario, action_layer="residual")
    core._restart_compiled = lambda idx, full=False: False  # the numpy path,
    with mock.patch.object(PlanTable, "fits", lambda self, other: False):  # a fresh plan table,
        # and no start reused: every reset the numpy path of the earlier versions
        partial = _episodes(core, partial=True, on_reset=lambda c: setattr(c, "_fixed_start", None))
    for a, b in zip(full, partial, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_fixed_plans_reused_start_is_the_plans_start() -> None:
    """After many resets of the paper's scenario the robots start where the plan's q_des(0)
    puts them (inverse kinematics of eqs. 3-5), up to the scenario's start offsets (none)."""
    core = FormationCore(1, scenario="paper", action_layer="velocity")
    for _ in range(3):
        _episodes(core, partial=False, rounds=2)
    q0 = core.scenario.make_plan(core.sim._ep.seed, core.sim._ep.episode, dt=core.dt)(0.0)[0]
    x0 = geometry.inverse(q0).reshape(1, 3, 2)
    pose = core.sim.pose  # (N, R, 3): x, y, psi
    np.testing.assert_allclose(pose[..., :2], x0, atol=1e-12)
    np.testing.assert_allclose(pose[..., 2], np.pi / 2 - q0[:, 2:3] * np.ones((1, 3)), atol=1e-12)


def test_reset_indices_reach_the_kernels_contiguous_and_writeable() -> None:
    """One compiled signature for every caller's indices: strided or read-only int64 arrays
    are copied, flatnonzero's are passed on (a view, no copy)."""
    core = FormationCore(8, scenario="paper")
    plain = np.flatnonzero(np.arange(8) % 2 == 0)
    assert np.shares_memory(core.sim._indices(plain), plain)
    frozen = plain.copy()
    frozen.setflags(write=False)
    for given in (np.arange(8)[::2], frozen, [0, 2, 4, 6], np.array([0, 2, 4, 6], np.int32)):
        got = core.sim._indices(given)
        assert got.dtype == np.int64 and got.flags.c_contiguous and got.flags.writeable
        np.testing.assert_array_equal(got, plain)
        assert not np.shares_memory(got, frozen)
    assert frozen.flags.writeable is False  # the caller's array untouched
