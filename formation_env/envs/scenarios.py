"""Named scenarios: what a formation is asked to do and how the world is randomised.

A scenario is plain data (a frozen dataclass), so switching from training to a held-out
test is a parameter swap: ``parallel_env(scenario="test_payload")`` or
``env.reset(options={"scenario": "test_payload"})``.

Training and test sets are kept apart by construction: ``train`` draws circles, lines and
random smooth curves; the held-out ``test_trajectories`` uses lemniscates, a family the
training never sees; the paper-trajectory tests use the paper's path and shapes, which
``train`` does not contain either. Evaluations should also use seeds that training did not
(the benchmark uses seeds from 10**6 on).

Your own tasks: ``Scenario.from_trajectory(name, fn, duration)`` turns a desired formation
trajectory ``fn(t) -> (q_des, q_des_dot)`` into a scenario the compiled env step runs
(tabulated on the control grid, validated when built), and ``Scenario(name, plan=...)``
takes any one-formation FormationPlan or a plan factory of (seeds, episodes, dt); the
scenario's randomisation applies to the robots as for the named ones.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any

import numpy as np

from formation_env.errors import ConfigError
from formation_env.planning import PLAN_NAMES, FormationPlan, make_plan, random_plan, tabulate
from formation_env.planning._args import _episodes, _seeds
from formation_env.planning.families import RandomPlanSpec
from formation_env.sim.simulator import Randomization
from formation_env.validation import config_real

__all__ = ["DEFAULT_DURATION", "HELD_OUT_ROBOTS", "SCENARIOS", "TRAIN_ROBOTS", "PlanFactory", "Scenario",
           "TrajectoryTask", "get_scenario"]

#: Episode length [s] of a scenario that does not say (the paper's run).
DEFAULT_DURATION = 60.0

#: ``factory(seeds (n,) uint64, episodes (n,) uint64, dt [s], **plan_kwargs)`` -> a plan of
#: n formations (formation k's from seeds[k], episodes[k]); tables on the grid of step dt.
PlanFactory = Callable[..., FormationPlan]


@dataclass(frozen=True, eq=False)
class TrajectoryTask:
    """A plan factory for a user's ``fn(t) -> (q_des, q_des_dot)``: every formation follows
    fn, tabulated (:func:`formation_env.planning.tabulate`) at the env's dt the first time
    that dt is asked for, then the same table (one copy per env, however many formations).

    Attributes:
        fn: the trajectory function (see :func:`~formation_env.planning.tabulate`).
        duration: tabulated span [s] (the episode length).
        name: label of the trajectory.
    """

    fn: Callable[[np.ndarray], tuple[Any, Any]]
    duration: float
    name: str = "custom"
    _plans: dict[float, FormationPlan] = field(default_factory=dict, init=False, repr=False)

    def plan(self, dt: float) -> FormationPlan:
        """The one-formation plan of fn tabulated at step dt [s] (cached per dt)."""
        if dt not in self._plans:
            self._plans[dt] = tabulate(self.fn, self.duration, dt, self.name)
        return self._plans[dt]

    def __call__(self, seeds: np.ndarray, episodes: np.ndarray, dt: float) -> FormationPlan:
        return self.plan(dt).select(np.zeros(len(seeds), dtype=np.int64))


_Plan = str | FormationPlan | PlanFactory


@dataclass(frozen=True)
class Scenario:
    """One task family.

    Attributes:
        name: registry name.
        plan: what the formations are asked to do. A planning-layer name for
            :func:`formation_env.planning.make_plan` (or "random"); a one-formation
            :class:`~formation_env.planning.FormationPlan` every formation follows
            (analytic, or a table from :func:`~formation_env.planning.tabulate`, which
            must then be on the env's dt); or a plan factory ``factory(seeds, episodes,
            dt, **plan_kwargs)`` returning a plan of len(seeds) formations (see
            :data:`PlanFactory`; :meth:`from_trajectory` builds one from a function of t).
        plan_kwargs: keyword arguments of the plan factory (e.g. families for "random").
        randomization: robot-layer randomisation (theta, payload, noise, initial offsets).
        duration: episode length [s] (truncation: the env's default max_cycles is
            duration / dt). Default: the plan's table span for a tabulated plan or
            :class:`TrajectoryTask`, the scene's duration for a scene, else 60 s (the
            paper's run).
        scene: an obstacle scene (:data:`formation_env.obstacles.scenes.SCENES` name, or a
            :data:`~formation_env.obstacles.scenes.SceneFactory`): it then gives each
            episode its plan, its obstacles and the ``scheduled`` planner's shape schedule
            (``plan`` and ``plan_kwargs`` are not used). None: no obstacles.
    """

    name: str
    plan: _Plan = "paper"
    plan_kwargs: dict[str, Any] = field(default_factory=dict)
    randomization: Randomization = field(default_factory=Randomization)
    duration: float | None = None
    scene: str | Callable[..., Any] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"Scenario.name must be a non-empty string, got {self.name!r}")
        if isinstance(self.scene, str):
            from formation_env.obstacles.scenes import SCENES

            if self.scene not in SCENES:
                raise ConfigError(f"Scenario.scene: unknown scene {self.scene!r}; known: {', '.join(SCENES)}")
        elif self.scene is not None and not callable(self.scene):
            raise ConfigError(f"Scenario.scene must be a scene name, a scene factory or None, got "
                              f"{type(self.scene).__name__}")
        plan = self.plan
        if isinstance(plan, str):
            if plan != "random" and plan not in PLAN_NAMES:
                raise ConfigError(f"Scenario.plan: unknown plan {plan!r}; known: random, "
                                  f"{', '.join(PLAN_NAMES)}")
        elif isinstance(plan, FormationPlan):
            if plan.num_formations != 1:
                raise ConfigError(f"Scenario.plan: a FormationPlan must have one formation (each "
                                  f"formation of the env follows it), got {plan.num_formations}")
        elif not callable(plan):
            raise ConfigError(f"Scenario.plan must be a plan name, a FormationPlan or a plan factory, "
                              f"got {type(plan).__name__}")
        if not isinstance(self.plan_kwargs, Mapping):
            raise ConfigError(f"Scenario.plan_kwargs must be a dict, got {type(self.plan_kwargs).__name__}")
        if isinstance(plan, FormationPlan) and self.plan_kwargs:
            raise ConfigError("Scenario.plan_kwargs: a FormationPlan takes no keyword arguments")
        if not isinstance(self.randomization, Randomization):
            raise ConfigError(f"Scenario.randomization must be a Randomization, got "
                              f"{type(self.randomization).__name__}")
        if plan == "random":  # the fixed plans check their keywords when built
            known = [p for p in inspect.signature(random_plan).parameters
                     if p not in ("seeds", "episode", "n")]
            unknown = sorted(set(self.plan_kwargs) - set(known))
            if unknown:
                raise ConfigError(f"Scenario.plan_kwargs: random plans do not take {unknown}; "
                                  f"known: {', '.join(known)}")
        duration = self.duration
        if duration is None and isinstance(self.scene, str):
            from formation_env.obstacles.scenes import SCENE_DURATIONS

            duration = SCENE_DURATIONS[self.scene]
        if duration is None:
            duration = DEFAULT_DURATION
            if isinstance(plan, FormationPlan) and plan.tables is not None:
                duration = plan.tables[0].duration
            elif isinstance(plan, TrajectoryTask):
                duration = plan.duration
        object.__setattr__(self, "duration", config_real(duration, "Scenario.duration", low=0.0,
                                                         strict=True))

    @classmethod
    def from_trajectory(cls, name: str, fn: Callable[[np.ndarray], tuple[Any, Any]],
                        duration: float | None = None, *, randomization: Randomization | None = None,
                        dt: float = 0.1) -> Scenario:
        """A scenario whose formations follow ``fn(t) -> (q_des, q_des_dot)``.

        Args:
            name: scenario (and trajectory) name.
            fn: the desired trajectory, numpy-vectorised over a 1-D array of times [s]
                (see :func:`formation_env.planning.tabulate` for the conventions);
                e.g. :func:`formation_env.planning.waypoint_trajectory`.
            duration: episode length [s]; default ``fn.duration`` if fn has one.
            randomization: robot-layer randomisation (default none).
            dt: the grid fn is tabulated and validated on now [s] (the default Ts), so
                bad output is a ConfigError here; an env of another dt tabulates afresh
                at its first reset.
        """
        if duration is None:
            duration = getattr(fn, "duration", None)
            if duration is None:
                raise ConfigError(f"scenario {name!r}: give the duration [s] (fn has no .duration)")
        task = TrajectoryTask(fn, config_real(duration, f"scenario {name!r}: duration", low=0.0,
                                              strict=True), name)
        task.plan(config_real(dt, f"scenario {name!r}: dt", low=0.0, strict=True))  # validate now
        return cls(name, plan=task, randomization=Randomization() if randomization is None
                   else randomization, duration=task.duration)

    def make_plan(self, seeds: np.ndarray, episodes: np.ndarray, dt: float = 0.1) -> FormationPlan:
        """The plans of len(seeds) formations (random ones keyed by seed and episode), for an
        env of control period ``dt`` [s] (tables must be on its grid: ConfigError if not)."""
        n = len(seeds)
        plan = self.plan
        if plan == "random":
            return self._random_spec.draw(_seeds(seeds, None), _episodes(episodes, n))
        if isinstance(plan, str):
            return self._single_plan.select(np.zeros(n, dtype=np.int64))
        if isinstance(plan, FormationPlan):
            out = plan.select(np.zeros(n, dtype=np.int64))
        else:
            out = plan(seeds, episodes, dt, **self.plan_kwargs)
            if not isinstance(out, FormationPlan) or out.num_formations != n:
                got = f"{out.num_formations} formations" if isinstance(out, FormationPlan) else \
                    type(out).__name__
                raise ConfigError(f"scenario {self.name!r}: the plan factory must return a FormationPlan "
                                  f"of {n} formations, got {got}")
        out.require_grid(dt)
        return out

    def make_scene(self, seeds: np.ndarray, episodes: np.ndarray, dt: float = 0.1) -> Any:
        """The obstacle scene of len(seeds) formations (:class:`formation_env.obstacles.scenes.Scene`:
        plan, obstacles, schedule), or None for a scenario without one."""
        if self.scene is None:
            return None
        from formation_env.obstacles.scenes import SCENES, Scene

        factory = SCENES[self.scene] if isinstance(self.scene, str) else self.scene
        n = len(seeds)
        out = factory(_seeds(seeds, None), _episodes(episodes, n), dt)
        if not isinstance(out, Scene) or out.plan.num_formations != n or len(out.obstacles) != n:
            raise ConfigError(f"scenario {self.name!r}: the scene factory must return a Scene of {n} "
                              f"formations")
        out.plan.require_grid(dt)
        return out

    @property
    def has_obstacles(self) -> bool:
        """True if episodes of this scenario have an obstacle scene."""
        return self.scene is not None

    @property
    def _random_spec(self) -> RandomPlanSpec:
        """random_plan's keywords, checked at the first plan and again only when plan_kwargs
        changed since (a dict: even a frozen Scenario's can be edited in place)."""
        key = _snapshot(self.plan_kwargs)
        cached = self.__dict__.get("_spec_cache")
        if cached is None or cached[0] != key:
            cached = (key, RandomPlanSpec.build(**self.plan_kwargs))
            object.__setattr__(self, "_spec_cache", cached)
        return cached[1]

    @cached_property
    def _single_plan(self) -> FormationPlan:
        """A fixed plan is the same for every formation: built (and checked) once."""
        return make_plan(self.plan, n=1, **self.plan_kwargs)

    @property
    def is_random_plan(self) -> bool:
        return self.plan == "random"

    def replace(self, **changes: Any) -> Scenario:
        return dataclasses.replace(self, **changes)


def _snapshot(kwargs: Mapping[str, Any]) -> tuple:
    """Plan keywords as comparable plain values (arrays as nested lists): equal snapshots,
    equal keywords."""
    return tuple(sorted((k, np.asarray(v, dtype=object).tolist()) for k, v in kwargs.items()))


_NOISE = Randomization(pose_noise=(0.01, 0.01, 0.02), vel_noise=(0.02, 0.04))

#: Robots no training scenario drives (``test_robots``): the other identified Pioneers of
#: Martins' sets, alone and mixed. Not the wheelchair, Khepera III or RobuLAB-10: their
#: point of interest a and actuator limits are not in the sources of their theta, and the
#: env's a = 0.2 m and Pioneer limits would make them other robots than those identified.
HELD_OUT_ROBOTS = ("pioneer3dx", "pioneer2", "pioneer2_computer")
_TEST_ROBOT_SETS = (*HELD_OUT_ROBOTS, HELD_OUT_ROBOTS, ("pioneer2", "pioneer3dx", "pioneer2_computer"))
#: What ``train_robots`` drives: the two Pioneer 3-DX sets not held out, alone and mixed.
TRAIN_ROBOTS = ("pioneer3dx_laser", "pioneer3dx_laut")
_TRAIN_ROBOT_SETS = (*TRAIN_ROBOTS, ("pioneer3dx_laser", "pioneer3dx_laut", "pioneer3dx_laser"),
                     ("pioneer3dx_laut", "pioneer3dx_laser", "pioneer3dx_laut"))

# Randomised training: trajectories, shapes, theta +-40 %, payloads, noise, offsets.
_TRAIN = Scenario(
    "train",
    plan="random",
    plan_kwargs={"families": ("circle", "line", "smooth")},
    randomization=Randomization(
        theta_scale=0.4, payload_prob=0.3, payload_time=(10.0, 50.0),
        pose_noise=(0.005, 0.005, 0.01), vel_noise=(0.01, 0.02),
        init_offset=(0.15, 0.15, 0.15),
    ),
)

SCENARIOS: MappingProxyType[str, Scenario] = MappingProxyType(
    {
        # The paper's Section V: nominal robots, start in the desired formation.
        "paper": Scenario("paper"),
        "train": _TRAIN,
        # "train" over a distribution of robots: TRAIN_ROBOTS' sets, theta +-60 % of each,
        # never HELD_OUT_ROBOTS' sets. Pioneer 3-DX (th1, th3, th5) and Pioneer 2 (th3, th5)
        # lie outside every training preset's box; Pioneer 2 with computer lies inside the
        # Pioneer 3-DX-with-laser box (interpolation, not extrapolation; tested).
        "train_robots": _TRAIN.replace(name="train_robots", randomization=dataclasses.replace(
            _TRAIN.randomization, theta_scale=0.6, robot_sets=_TRAIN_ROBOT_SETS)),
        # Held-out tests on the paper's trajectory.
        "test_theta": Scenario("test_theta", randomization=Randomization(theta_scale=0.4)),
        "test_payload": Scenario(
            "test_payload",
            randomization=Randomization(payload_prob=1.0, payload_time=(20.0, 40.0),
                                        payload_scale=(1.3, 1.6)),
        ),
        "test_noise": Scenario("test_noise", randomization=_NOISE),
        # Held-out robots (HELD_OUT_ROBOTS, alone and mixed; +-10 % unit to unit), started
        # off the desired formation; every compensator starts from the env's nominal
        # estimates, as everywhere (it is not told which robot it drives).
        "test_robots": Scenario(
            "test_robots",
            randomization=Randomization(theta_scale=0.1, init_offset=(0.1, 0.1, 0.1),
                                        robot_sets=_TEST_ROBOT_SETS),
        ),
        # Held-out trajectory family (never in "train"), with random shapes and theta.
        "test_trajectories": Scenario(
            "test_trajectories",
            plan="random",
            plan_kwargs={"families": ("lemniscate",)},
            randomization=Randomization(theta_scale=0.2, init_offset=(0.1, 0.1, 0.1)),
        ),
        # Obstacle scenes (formation_env.obstacles.scenes; the on-line planning layer's
        # tasks): nominal robots, no noise, started in the desired formation.
        "corridor": Scenario("corridor", scene="corridor"),
        "gap": Scenario("gap", scene="gap"),
        "obstacle_field": Scenario("obstacle_field", scene="obstacle_field"),
        "paper_obstacles": Scenario("paper_obstacles", scene="paper_obstacles"),
        # Training for agents that steer around obstacles: a corridor, a gap or a field per
        # episode (the benchmark's seeds 10**6 + k stay unseen).
        "train_obstacles": Scenario("train_obstacles", scene="mixed"),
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
