"""The on-line planning layer's analytical planners, one registry (:data:`ONLINE_PLANNERS`).

The paper's Fig. 1 puts an On-line Planning Layer between the off-line plan and the
control layer; it "changes the references in order to make the formation react to the
environment" and the paper's own run changes the shape between 14 s and 46 s "to
simulate, for example, an obstacle avoidance situation". Selectable by name
(``online_planner=`` of every face):

* ``none``: the off-line plan's references, unchanged (what the env did before).
* ``scheduled``: the paper's timed shape change: the scenario's obstacle scene carries the
  shape schedule designed off-line for its obstacles (:class:`formation_env.obstacles.scenes.Scene`),
  written into the plan at the episode's reset; on ``paper_obstacles`` that is the
  paper's own schedule, so the run equals the ``paper`` scenario's. A scenario without a
  scene keeps its plan's own schedule.
* ``reactive``: :class:`ReactivePlanner`, rule-based and on-line: every step it shifts the
  desired centroid sideways and blends the shape towards a column where the plan ahead
  would bring a robot near an obstacle (the compiled rule:
  :func:`formation_env.online.kernels.reactive_plan`), rate-limited.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from formation_env.errors import ConfigError
from formation_env.obstacles.constants import ROBOT_RADIUS
from formation_env.online.constants import MAX_OFFSETS, MAX_SAMPLES, NO_PLANNER, REACTIVE
from formation_env.registry import Registry
from formation_env.validation import config_int, config_real

__all__ = ["ONLINE_PLANNERS", "OnlinePlanner", "ReactivePlanner"]


@dataclass(frozen=True)
class OnlinePlanner:
    """One on-line planner: its name, its code in the compiled step, what it does."""

    name: str
    #: online.constants NO_PLANNER (nothing in the step) or REACTIVE
    code: int
    #: at reset, the plan's shape schedule is replaced by the scene's (``scheduled``)
    uses_schedule: bool
    summary: str


#: The on-line planners by name (``online_planner=`` of every face, ``--online-planner``).
ONLINE_PLANNERS: Registry[OnlinePlanner] = Registry("online_planner", [
    ("none", OnlinePlanner("none", NO_PLANNER, False, "the off-line plan's references, unchanged")),
    ("scheduled", OnlinePlanner("scheduled", NO_PLANNER, True,
                                "the paper's timed shape change, designed off-line for the scene")),
    ("reactive", OnlinePlanner("reactive", REACTIVE, False,
                               "shifts the centroid and narrows the shape near obstacles, rate-limited")),
])


@dataclass(frozen=True)
class ReactivePlanner:
    """The reactive planner's settings (the env's choice; the paper gives none).

    Attributes:
        offset_max: lateral offsets tried, +- this [m] (2 m: the obstacle scenes' gaps are
            within 1 m of the path, fields' circles within 2.5 m).
        offset_step: their spacing [m].
        sample_period: time between the plan samples checked [s]; at the scenes' <= 0.46
            m/s a robot moves <= 0.23 m between samples, less than twice its 0.15 m
            footprint plus the margin, so it cannot cross a thin wall between two samples.
        samples_ahead: samples ahead (9 s at 0.5 s: time enough to shift 1 m sideways or
            reach the column before an obstacle).
        margin: clearance [m] a candidate must keep between every footprint and obstacle.
        radius: a robot's footprint radius [m] (also the obstacle-contact radius).
        region: the plan's centroid closer than this [m] to an obstacle is "in the obstacle
            region" (the benchmark's inside / outside formation errors).
        omega: natural frequency [rad/s] of the critically damped filter o and l follow
            their targets through (:func:`formation_env.online.kernels.second_order`).
        offset_rate, offset_acc: |d o / dt| [m/s] and |d^2 o / dt^2| [m/s^2] bounds (a
            1 m shift takes ~7 s: a unicycle moving at 0.3 m/s turns <= 34 degrees).
        blend_rate, blend_acc: |d l / dt| [1/s] and |d^2 l / dt^2| [1/s^2] bounds (~5 s
            from triangle to column).
        w_blend, w_offset, w_change: the choice's cost weights (narrowing, offset from the
            plan, change of offset): a narrower formation is preferred to a long detour
            only when its cost is lower.
    """

    offset_max: float = 2.0
    offset_step: float = 0.2
    sample_period: float = 0.5
    samples_ahead: int = 18
    margin: float = 0.1
    radius: float = ROBOT_RADIUS
    region: float = 2.0
    omega: float = 1.0
    offset_rate: float = 0.2
    offset_acc: float = 0.1
    blend_rate: float = 0.3
    blend_acc: float = 0.2
    w_blend: float = 1.0
    w_offset: float = 0.5
    w_change: float = 0.2

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            name = f"ReactivePlanner.{f.name}"
            if f.type == "int":
                object.__setattr__(self, f.name, config_int(value, name, low=0))
            else:
                strict = f.name not in ("margin", "w_blend", "w_offset", "w_change")
                object.__setattr__(self, f.name, config_real(value, name, low=0.0, strict=strict))
        # offset_max / offset_step whole: the grid -offset_max + k offset_step holds 0 (the
        # plan itself), else a planner with nothing near would still shift the references
        half = self.offset_max / self.offset_step
        if abs(half - round(half)) > 1e-9 or 2 * round(half) + 1 > MAX_OFFSETS:
            raise ConfigError(f"ReactivePlanner: offset_max / offset_step must be a whole number <= "
                              f"{(MAX_OFFSETS - 1) // 2} (so that the offsets include 0), got {half!r}")
        if not 1 <= self.samples_ahead <= MAX_SAMPLES:
            raise ConfigError(f"ReactivePlanner: samples_ahead must be in 1..{MAX_SAMPLES}, got "
                              f"{self.samples_ahead}")
