"""The compiled partial resets (kernels.restart_random for random plans, kernels.restart_fixed
for fixed ones) are FormationCore.restart's numpy path to the bit, are used only where they
apply, and change nothing when they refuse."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from formation_env import ConfigError
from formation_env.envs import kernels as K
from formation_env.envs.core import _RUNNING_INDEXES, FormationCore
from formation_env.envs.scenarios import SCENARIOS, Scenario
from formation_env.planning import waypoint_trajectory


def _run(layer: str, scenario: str | Scenario, compiled: bool, n: int = 24, steps: int = 160,
         switch_to: Scenario | None = None, **kwargs: object) -> dict:
    """n formations under fixed random actions, every finished one restarted (from step 40
    on into ``switch_to`` if given; n = 1: full resets); all the state a later step reads,
    and how many restarts took the compiled path (in all, and from step 40 on: "late")."""
    core = FormationCore(n, scenario=scenario, action_layer=layer, max_cycles=37, **kwargs)  # truncations too
    r = core.num_robots
    used, late, step = [0], [0], [0]
    own = core._restart_compiled

    def counted(idx: np.ndarray, full: bool = False) -> bool:
        done = compiled and own(idx, full)
        used[0] += done
        late[0] += done and step[0] >= 40
        return done

    core._restart_compiled = counted
    core.reset(seed=11)
    rng = np.random.default_rng(5)
    obs, resets = [], 0
    for k in range(steps):
        step[0] = k
        if k == 40 and switch_to is not None:
            core.scenario = switch_to  # the later auto-resets draw from it
        core.advance(rng.uniform(-1, 1, (n, r, 2)))
        done = core.outputs.terminated | core.outputs.truncated
        if done.any():
            resets += int(done.sum())
            core.restart(indices=None if n == 1 else np.flatnonzero(done))
        obs.append(core.obs.copy())
    ep = core.sim._ep
    return {"obs": np.array(obs), "signals": core.signals, "state": core.sim._state.copy(),
            "theta": ep.theta.copy(), "coef": core.sim._coef.copy(), "episode": ep.episode.copy(),
            "seed": ep.seed.copy(), "delta": ep.delta.copy(), "events": core.sim._events_pending,
            "payload": (ep.payload_at.copy(), ep.payload_factor.copy()), "plans": core._plans.arrays,
            "family": core._plans.family.copy(), "plan_q": core.plan(np.full(n, 3.7))[0],
            "metrics": core.episode_metrics(), "theta_hat": core.theta_hat,
            "resets": resets, "compiled": used[0], "late": late[0]}


def _equal(a: object, b: object) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    if a is None or isinstance(a, (int, float)):
        return a == b
    return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=np.asarray(a).dtype.kind == "f")


def _same(fast: dict, slow: dict) -> None:
    assert fast["compiled"] > 0 and slow["compiled"] == 0
    assert fast["resets"] == slow["resets"] > 0
    for key in fast:
        if key not in ("compiled", "late"):
            assert _equal(fast[key], slow[key]), key


@pytest.mark.parametrize("layer", ["velocity", "compensation", "residual", "planning", "control"])
@pytest.mark.parametrize("scenario", ["train", "train_robots", "test_trajectories"])
def test_the_compiled_partial_reset_is_the_numpy_path_to_the_bit(layer: str, scenario: str) -> None:
    _same(_run(layer, scenario, True), _run(layer, scenario, False))


@pytest.mark.parametrize(("layer", "scenario"), [
    *((layer, "paper") for layer in ("velocity", "compensation", "residual", "planning", "control")),
    *(("compensation", s) for s in ("test_theta", "test_payload", "test_noise", "test_robots"))])
def test_the_compiled_fixed_plan_reset_is_the_numpy_path_to_the_bit(layer: str, scenario: str) -> None:
    _same(_run(layer, scenario, True), _run(layer, scenario, False))


@pytest.mark.parametrize(("scenario", "kwargs"), [
    ("paper", {"n": 1, "steps": 400}),  # full resets (the N = 1 faces' auto-reset)
    ("paper", {"num_robots": 4, "formation_shape": {"times": [3.0], "transition": 2.0,
                                                    "shapes": [[1.0, 1.0, np.pi / 3, 0.0, -1.4],
                                                               [0.8, 0.8, np.pi / 3, 0.0, -1.2]]}}),
    ("train", {"switch_to": SCENARIOS["paper"]}),  # paper's rows padded to train's wider table
    ("paper", {"switch_to": SCENARIOS["test_payload"]})])  # a fixed plan's row per scenario
def test_the_fixed_plan_reset_with_full_resets_r_robots_and_switches(scenario: str, kwargs: dict) -> None:
    fast = _run("compensation", scenario, True, **kwargs)
    slow = _run("compensation", scenario, False, **kwargs)
    _same(fast, slow)
    assert fast["late"] > 0  # (after a switch: the new scenario's fixed row, not only the first's)


def test_a_fixed_plan_full_reset_into_a_wider_table_takes_the_numpy_path() -> None:
    """A full reset must leave the table PlanTable(plan) would make: with paper's rows padded
    into train's wider table, the compiled restart refuses it (and partial resets take it)."""
    core = FormationCore(3, scenario="train")
    core.reset(seed=0)
    core.scenario = "paper"
    core.reset(indices=[0])  # numpy: the row is taken from here
    assert core._fixed_row is not None and not core._fixed_row.exact
    assert core._restart_compiled(np.array([1]))
    before = core._plans.widths
    assert not core._restart_compiled(np.arange(3), full=True)
    core.reset()
    assert core._plans.widths != before and core._fixed_row.exact
    assert core._restart_compiled(np.arange(3), full=True)


def test_a_make_plan_override_is_not_taken_for_fixed() -> None:
    class Mine(Scenario):
        def make_plan(self, keys, episodes, dt=0.1):  # noqa: ANN001, ANN201 - a user's subclass
            return super().make_plan(keys, episodes, dt=dt)

    core = FormationCore(2, scenario=Mine("mine", plan="paper"))
    core.reset(seed=0)
    assert core._fixed_row is None and not core._restart_compiled(np.array([0]))


def test_it_pads_plans_with_fewer_switches_and_smooth_transitions() -> None:
    """After a switch to a scenario whose plans have fewer shape switches (and a transition)
    than the table holds, the compiled rows are padded as PlanTable.write pads them."""
    many = Scenario("many", plan="random", plan_kwargs={"families": ("circle", "smooth"), "num_switches": 4},
                    randomization=SCENARIOS["train"].randomization)
    few = Scenario("few", plan="random", plan_kwargs={"families": ("line", "smooth"), "num_switches": 1,
                                                       "transition": 2.0})
    _same(_run("residual", many, True, switch_to=few), _run("residual", many, False, switch_to=few))


def test_seeded_resets_and_scenario_options_take_the_numpy_path() -> None:
    core = FormationCore(4, scenario="train")
    core.reset(seed=0)
    used = []
    own = core._restart_compiled
    def counted(idx, full=False):
        done = own(idx, full)
        used.append((full, done))
        return done

    core._restart_compiled = counted
    core.reset(indices=[1], seed=5)
    core.reset(indices=[2], options={"scenario": "train"})
    core.reset(seed=1)
    assert used == []
    core.reset(indices=[3])
    core.reset()  # a full seedless reset (the N = 1 faces' auto-reset) is compiled too
    assert used == [(False, True), (True, True)]


def test_it_zeroes_every_running_index() -> None:
    core = FormationCore(3, scenario="train")
    core.reset(seed=0)
    for _ in range(5):
        core.advance(np.full((3, 3, 2), 0.3))
    for name in _RUNNING_INDEXES:
        assert np.all(getattr(core._outputs, name) != 0.0), name
    assert core._restart_compiled(np.array([1]))
    for name in _RUNNING_INDEXES:
        got = getattr(core._outputs, name)
        assert got[1] == 0.0 and got[0] != 0.0 and got[2] != 0.0, name


def test_a_rejected_scenario_switch_changes_nothing() -> None:
    """A partial reset into a scenario whose robot set does not fit raises before the core
    takes the scenario or rewrites a plan row."""
    tr = SCENARIOS["train"]
    bad = tr.replace(name="bad", randomization=dataclasses.replace(tr.randomization,
                                                                   robot_sets=(("pioneer3dx", "pioneer2"),)))
    core = FormationCore(3, scenario="test_trajectories")
    core.reset(seed=1)
    before = [a.copy() for a in core._plans.arrays]
    with pytest.raises(ConfigError, match="robot_sets"):
        core.reset(indices=[1], options={"scenario": bad})
    assert core.scenario.name == "test_trajectories"
    assert all(np.array_equal(a, b) for a, b in zip(before, core._plans.arrays, strict=True))
    core.reset(indices=[1])  # and the core still resets


def test_it_applies_to_analytic_plans_without_obstacles_only() -> None:
    idx = np.array([1])
    table = Scenario.from_trajectory("table", waypoint_trajectory(
        np.linspace(0.0, 20.0, 5), np.c_[np.sin(np.linspace(0.0, np.pi, 5)), np.linspace(0.0, 4.0, 5)]))
    for scenario in (table, "corridor"):  # tabulated, obstacles
        core = FormationCore(2, scenario=scenario)
        core.reset(seed=0)
        assert core._restart_compiled(idx) is False
    for scenario in ("train", "paper"):  # random, fixed
        core = FormationCore(2, scenario=scenario)
        core.reset(seed=0)
        assert core._restart_compiled(np.zeros(0, np.int64)) is False
        assert core._restart_compiled(idx) is True


def test_a_refused_fixed_restart_changes_nothing() -> None:
    """A row of other widths (or robots) than the records' is refused before any write."""
    core = FormationCore(3, scenario="paper")
    core.reset(seed=2)
    core.advance(np.zeros((3, 3, 2)))
    offset, velocity, terms, times, shapes, transition, pose0 = core._fixed_row.arrays
    sim = core.sim

    def state() -> list[np.ndarray]:
        ep = sim._ep
        return [sim._state, ep.episode, ep.theta, ep.step, *core._plans.arrays, core._outputs.iae_p]

    before = [a.copy() for a in state()]
    nominal = np.broadcast_to(sim.robot.theta, (2, 3, 6)).copy()
    for bad in ((np.zeros((3, 2, terms.shape[2] + 1)), times, pose0),
                (terms, np.zeros(times.size + 1), pose0), (terms, times, np.zeros((4, 3)))):
        code = K.restart_fixed(np.array([0, 2]), core._records, offset, velocity, bad[0], bad[1], shapes,
                               transition, bad[2], sim.randomization.as_array(0.1), nominal)
        assert code == K.NOT_RESTARTED
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(before, state(), strict=True))


def test_a_refused_restart_changes_nothing() -> None:
    """A plan that is not finite (here: NaN speed bounds) is refused before any write."""
    core = FormationCore(3, scenario="train")
    core.reset(seed=2)
    core.advance(np.zeros((3, 3, 2)))
    spec = core.scenario._random_spec
    cst = spec.constants.copy()
    cst[0] = cst[1] = np.nan  # v_lo, v_hi
    sim = core.sim

    def state() -> list[np.ndarray]:
        ep = sim._ep
        return [sim._state, ep.episode, ep.seed, ep.theta, ep.step, ep.delta, ep.payload_at,
                ep.payload_factor, sim._coef, *core._plans.arrays, core._outputs.iae_p,
                core._signals.prev_action]

    before = [a.copy() for a in state()]
    code = K.restart_random(np.array([0, 2]), core._records, spec.draw_lanes, spec.draw_step,
                            spec.num_terms, spec.num_switches, spec.codes, cst, spec.transition,
                            sim.randomization.as_array(0.1),
                            np.broadcast_to(sim.robot.theta, (2, 3, 6)).copy(), np.empty(2, np.int64))
    assert code == K.NOT_RESTARTED
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(before, state(), strict=True))
