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

import numpy as np

from formation_env.errors import ConfigError
from formation_env.obstacles.constants import COLUMN_SHAPE, ROBOT_RADIUS
from formation_env.online.constants import MAX_OFFSETS, MAX_SAMPLES, NO_PLANNER, REACTIVE
from formation_env.registry import Registry
from formation_env.validation import config_int, config_real

__all__ = ["ONLINE_PLANNERS", "OnlinePlanner", "ReactivePlanner", "column_shape"]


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


def column_shape(num_robots: int, held: np.ndarray | None = None) -> np.ndarray:
    """The column the on-line planners narrow a formation of R robots to, (2R - 3,) =
    [pF, qF, betaF, d_4, ..., d_R] (the shape part of eq. 6's q for R robots,
    :mod:`formation_env.geometry.cluster`).

    R = 3: :data:`formation_env.obstacles.constants.COLUMN_SHAPE`. R > 3: a file of places
    COLUMN_SHAPE's pF (0.6 m) apart on the axis, R2 and R3 off it by as much as in
    COLUMN_SHAPE (0.08 m; on the axis the leading triangle would be degenerate), the others
    on it: as narrow as the three robots' column whatever R, 0.6 m longer a robot. The robots
    take the places in their order along the formation's axis in ``held`` (2R - 3,), the
    shape it holds (front first, ties in index order; None: R1, R2, ... in index order), so
    that a blend from ``held`` to the column keeps their order: with R2, R3 right behind R1
    the followers ahead of them in a polygon crossed them (robot-robot collisions at
    R >= 6), and a follower held ahead of R1 crossed R1. One exception: R1 stays ahead of R2
    and R3 (the triangle's frame has R1 ahead of its centroid, eqs. 3-5; were R1 behind
    them the column would face backwards), so a held R2 or R3 ahead of R1 falls in behind
    it. A choice of this library: the paper names no column for more than three robots.
    """
    from formation_env import geometry

    r = config_int(num_robots, "num_robots", low=3)
    tri = np.array(COLUMN_SHAPE)
    if r == 3:
        return tri
    # the triangle column at centroid 0, psiF = 0 faces +y (heading pi/2 - psiF)
    side = abs(geometry.inverse(np.array([0.0, 0.0, 0.0, *tri]))[2])  # R2's lateral offset
    if held is None:
        order = list(range(r))
    else:  # each robot's place along the axis in the held shape: its y at centroid 0, psiF = 0
        lon = geometry.inverse_n(np.concatenate([np.zeros(3), np.asarray(held, dtype=np.float64)]),
                                 check=False)[1::2]
        order = list(np.argsort(-np.round(lon, 9), kind="stable"))  # the frontmost first
        first = min(order.index(1), order.index(2))  # R1 ahead of R2 and R3
        if order.index(0) > first:
            order.remove(0)
            order.insert(first, 0)
    points = np.zeros((r, 2))
    for slot, k in enumerate(order):  # k: robot index (0: R1)
        points[k] = (-side if k == 1 else side if k == 2 else 0.0, -slot * tri[0])
    return geometry.forward_n(points.reshape(-1), check=True)[3:]
