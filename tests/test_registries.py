"""One registry per swappable layer, and compensator instances under the residual layer:
the env runs what it is given or refuses it, never something else."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.reproduce import METHODS
from formation_env.compensation import (
    COMPENSATORS,
    AdaptiveCompensation,
    Compensator,
    CompensatorGains,
    FixedCompensation,
    NoCompensation,
    make_compensator,
)
from formation_env.envs.action_layers import ACTION_LAYERS
from formation_env.envs.core import FormationCore
from formation_env.errors import ConfigError
from formation_env.planning import PLAN_NAMES, PLANS, make_plan
from formation_env.registry import Registry
from formation_env.robot import RobotParams

THETA = RobotParams().theta


def _rollout(residual_base, steps: int = 40, scenario: str = "test_payload") -> dict[str, np.ndarray]:
    core = FormationCore(4, scenario, action_layer="residual", residual_base=residual_base)
    core.reset(seed=3)
    rng = np.random.default_rng(1)
    obs = []
    for _ in range(steps):
        obs.append(core.step(rng.uniform(-1, 1, (4, 3, 2)))[0])
    return {"obs": np.array(obs), **core.episode_metrics()}


def _same(a: dict, b: dict) -> None:
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


@pytest.mark.parametrize("name, instance", [
    ("adaptive", lambda: AdaptiveCompensation(0.6 * THETA)),
    ("fixed", lambda: FixedCompensation(0.6 * THETA)),
    ("none", NoCompensation),
])
def test_an_instance_runs_exactly_as_its_name(name, instance):
    """estimate_error -0.4: the named bases start from 0.6 theta, as these instances do."""
    _same(_rollout(name), _rollout(instance()))


def test_an_instance_with_other_settings_runs_with_them():
    default = _rollout("adaptive")
    slow = _rollout(AdaptiveCompensation(0.6 * THETA, gains=CompensatorGains(1.0, 1.0, 0.5, 0.5)))
    assert not np.array_equal(default["obs"][-1], slow["obs"][-1])


def test_the_env_runs_a_copy_and_leaves_the_callers_instance_alone():
    comp = AdaptiveCompensation(0.6 * THETA)
    comp.reset(4)
    before = comp.theta_hat
    _rollout(comp)
    np.testing.assert_array_equal(comp.theta_hat, before)


class PythonCompensator(Compensator):
    """A user's compensator in plain numpy (no compiled form)."""

    name = "mine"

    def __call__(self, v_d, v_d_dot, v, dt):
        return 1.1 * np.asarray(v_d)


class TweakedFixed(FixedCompensation):
    """Inherits the compiled form of eq. 9 but computes something else in __call__."""

    def __call__(self, v_d, v_d_dot, v, dt):
        return super().__call__(v_d, v_d_dot, v, dt) + 0.01


@pytest.mark.parametrize("comp", [PythonCompensator(), TweakedFixed(0.6 * THETA)])
def test_a_compensator_the_step_cannot_run_is_refused_not_replaced(comp):
    with pytest.raises(ConfigError, match=f"residual_base {type(comp).__name__} has no compiled form"):
        FormationCore(2, "paper", action_layer="residual", residual_base=comp)


def test_estimates_for_another_batch_size_are_a_config_error():
    comp = FixedCompensation(np.broadcast_to(0.6 * THETA, (5, 3, 6)))
    with pytest.raises(ConfigError, match="cannot run 2 formations"):
        FormationCore(2, "paper", action_layer="residual", residual_base=comp)


def test_one_list_of_names_per_layer():
    assert COMPENSATORS.names == ("none", "fixed", "adaptive") == METHODS
    assert ACTION_LAYERS.names == ("velocity", "compensation", "residual", "planning", "control")
    assert [ACTION_LAYERS[n].code for n in ACTION_LAYERS] == [0, 1, 2, 3, 4]
    assert PLAN_NAMES == PLANS.names and "paper" in PLANS and "random_smooth" in PLANS
    assert isinstance(make_compensator("fixed", THETA), FixedCompensation)
    assert make_plan("circle", n=2)(np.zeros(2))[0].shape == (2, 6)


@pytest.mark.parametrize("registry, what", [(COMPENSATORS, "compensator"), (ACTION_LAYERS, "action_layer"),
                                            (PLANS, "plan")])
def test_an_unknown_name_is_a_config_error_listing_the_known_ones(registry, what):
    with pytest.raises(ConfigError, match=f"unknown {what} 'nope'; known: {', '.join(registry)}$"):
        registry.resolve("nope")
    with pytest.raises(ConfigError, match="unknown residual_base 3"):
        registry.resolve(3, "residual_base")


def test_a_registry_refuses_a_taken_name_and_keeps_its_order():
    reg = Registry("thing", [("b", 1), ("a", 2)])
    assert list(reg) == ["b", "a"] and reg["a"] == 2 and len(reg) == 2
    with pytest.raises(ConfigError, match="thing 'a' is already registered"):
        reg.register("a", 3)
    assert reg["a"] == 2
    with pytest.raises(ConfigError, match="non-empty string"):
        reg.register("", 4)


def test_options_for_a_compensator_that_takes_none_are_refused():
    with pytest.raises(ConfigError, match="'fixed' takes no options"):
        make_compensator("fixed", THETA, gamma=(1,) * 6)


def test_a_python_compensator_runs_through_the_baseline_policy():
    """The documented Python path for a compensator without a compiled form."""
    from baselines.paper_config import PaperSettings
    from baselines.policy import BaselinePolicy
    from baselines.reproduce import paper_compensator

    runs = []
    for method in ("adaptive", paper_compensator("adaptive", PaperSettings(), THETA), PythonCompensator()):
        core = FormationCore(2, "paper", action_layer="velocity")
        core.reset(seed=0)
        policy = BaselinePolicy(core, method)
        policy.reset()
        actions = []
        for _ in range(20):
            actions.append(policy.actions())
            core.step(np.clip(actions[-1], -1, 1))
        runs.append(np.array(actions))
        last = policy.controller.last
    np.testing.assert_array_equal(runs[0], runs[1])  # an instance = its name
    np.testing.assert_allclose(last.v_ref, 1.1 * last.v_d)  # the Python compensator's own law ran
    assert policy.method == "mine"
