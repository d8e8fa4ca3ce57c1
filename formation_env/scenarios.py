"""Named scenarios: what a formation is asked to do and how the world is randomised.

A scenario is plain data (a frozen dataclass), so switching from training to a held-out
test is a parameter swap: ``parallel_env(scenario="test_payload")`` or
``env.reset(options={"scenario": "test_payload"})``.

Training and test sets are kept apart by construction: ``train`` draws circles, lines and
random smooth curves; the held-out ``test_trajectories`` uses lemniscates, a family the
training never sees; the paper-trajectory tests use the paper's path and shapes, which
``train`` does not contain either. Evaluations should also use seeds that training did not
(the benchmark uses seeds from 10**6 on).
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any

import numpy as np

from formation_env.errors import ConfigError
from formation_env.planning import PLAN_NAMES, FormationPlan, make_plan, random_plan
from formation_env.simulator import Randomization
from formation_env.validation import config_real

__all__ = ["SCENARIOS", "Scenario", "get_scenario"]


@dataclass(frozen=True)
class Scenario:
    """One task family.

    Attributes:
        name: registry name.
        plan: planning-layer name for :func:`formation_env.planning.make_plan`, or "random".
        plan_kwargs: keyword arguments of the plan factory (e.g. families for "random").
        randomization: robot-layer randomisation (theta, payload, noise, initial offsets).
        duration: episode length [s] (truncation); 60 s is the paper's run.
    """

    name: str
    plan: str = "paper"
    plan_kwargs: dict[str, Any] = field(default_factory=dict)
    randomization: Randomization = field(default_factory=Randomization)
    duration: float = 60.0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"Scenario.name must be a non-empty string, got {self.name!r}")
        if self.plan != "random" and self.plan not in PLAN_NAMES:
            raise ConfigError(f"Scenario.plan: unknown plan {self.plan!r}; known: random, "
                              f"{', '.join(PLAN_NAMES)}")
        if not isinstance(self.plan_kwargs, Mapping):
            raise ConfigError(f"Scenario.plan_kwargs must be a dict, got {type(self.plan_kwargs).__name__}")
        if not isinstance(self.randomization, Randomization):
            raise ConfigError(f"Scenario.randomization must be a Randomization, got "
                              f"{type(self.randomization).__name__}")
        if self.plan == "random":  # the fixed plans check their keywords when built
            known = [p for p in inspect.signature(random_plan).parameters
                     if p not in ("seeds", "episode", "n")]
            unknown = sorted(set(self.plan_kwargs) - set(known))
            if unknown:
                raise ConfigError(f"Scenario.plan_kwargs: random plans do not take {unknown}; "
                                  f"known: {', '.join(known)}")
        object.__setattr__(self, "duration", config_real(self.duration, "Scenario.duration", low=0.0,
                                                         strict=True))

    def make_plan(self, seeds: np.ndarray, episodes: np.ndarray) -> FormationPlan:
        """The plans of len(seeds) formations (random ones keyed by seed and episode)."""
        n = len(seeds)
        if self.plan == "random":
            return random_plan(seeds, episodes, **self.plan_kwargs)
        return self._single_plan.select(np.zeros(n, dtype=np.int64))

    @cached_property
    def _single_plan(self) -> FormationPlan:
        """A fixed plan is the same for every formation: built (and checked) once."""
        return make_plan(self.plan, n=1, **self.plan_kwargs)

    @property
    def is_random_plan(self) -> bool:
        return self.plan == "random"

    def replace(self, **changes: Any) -> Scenario:
        return dataclasses.replace(self, **changes)


_NOISE = Randomization(pose_noise=(0.01, 0.01, 0.02), vel_noise=(0.02, 0.04))

SCENARIOS: MappingProxyType[str, Scenario] = MappingProxyType(
    {
        # The paper's Section V: nominal robots, start in the desired formation.
        "paper": Scenario("paper"),
        # Randomised training: trajectories, shapes, theta +-40 %, payloads, noise, offsets.
        "train": Scenario(
            "train",
            plan="random",
            plan_kwargs={"families": ("circle", "line", "smooth")},
            randomization=Randomization(
                theta_scale=0.4, payload_prob=0.3, payload_time=(10.0, 50.0),
                pose_noise=(0.005, 0.005, 0.01), vel_noise=(0.01, 0.02),
                init_offset=(0.15, 0.15, 0.15),
            ),
        ),
        # Held-out tests on the paper's trajectory.
        "test_theta": Scenario("test_theta", randomization=Randomization(theta_scale=0.4)),
        "test_payload": Scenario(
            "test_payload",
            randomization=Randomization(payload_prob=1.0, payload_time=(20.0, 40.0),
                                        payload_scale=(1.3, 1.6)),
        ),
        "test_noise": Scenario("test_noise", randomization=_NOISE),
        # Held-out trajectory family (never in "train"), with random shapes and theta.
        "test_trajectories": Scenario(
            "test_trajectories",
            plan="random",
            plan_kwargs={"families": ("lemniscate",)},
            randomization=Randomization(theta_scale=0.2, init_offset=(0.1, 0.1, 0.1)),
        ),
    }
)


def get_scenario(scenario: str | Scenario) -> Scenario:
    """Look a scenario up by name (or pass a Scenario through)."""
    if isinstance(scenario, Scenario):
        return scenario
    try:
        return SCENARIOS[scenario]
    except (KeyError, TypeError):
        raise ConfigError(
            f"unknown scenario {scenario!r}; known: {', '.join(SCENARIOS)}"
        ) from None
