"""Off-line Planning Layer (paper Sections II and V): desired pose/shape q_des(t) and its rate.

The layer hands the Control Layer ``q_des = [xFd, yFd, psiFd, pFd, qFd, betaFd]`` and its
analytic time derivative ``q_des_dot`` (eq. 6 uses both), for a batch of N formations that
may each follow different trajectory parameters, at per-formation times ``t`` (N,) [s].
Everything is float64 numpy, vectorised over formations: an evaluation is a handful of
array operations whatever N is.

* Centroid path, :class:`SinusoidPath`: each coordinate is
  ``x(t) = x0 + vx t + sum_k Ax_k sin(wx_k t + phx_k)`` (same for y), with analytic first
  and second derivatives. This family covers the paper's path (``x = 0.2 t``,
  ``y = 4 cos(pi t / 30)``, Section V), circles, the lemniscate of Gerono
  (``x = A sin wt, y = B sin 2wt``), straight lines and random smooth curves.
* Heading (Section V): ``psiFd = pi/2 - atan2(dy/dt, dx/dt) = atan2(dx/dt, dy/dt)``, i.e.
  measured clockwise from +y like psiF of eq. 3 (see :mod:`formation_env.geometry`), so
  R1 is placed ahead of the centroid along the path velocity. Wrapped to [-pi, pi).
  Its rate is ``psiFd_dot = -(x' y'' - y' x'') / (x'^2 + y'^2)``. The heading is undefined
  where the path speed vanishes: paths are screened at construction and every evaluation
  raises :class:`~formation_env.errors.ConfigError` if the speed drops below
  :data:`MIN_PATH_SPEED`.
* Shape, :class:`ShapeSchedule`: piecewise-constant ``[pF, qF, betaF]`` with switching
  times, either as steps (``transition = 0``, derivative 0, as the paper) or with a C2
  quintic smoothstep of duration ``transition`` [s] centred on each switch time.

:class:`FormationPlan` combines the two; factories build the paper's plan, circles,
lemniscates, lines and per-formation random plans (:func:`random_plan`, reproducible per
formation seed whatever the batch size). :func:`make_plan` dispatches by name.

* User-defined tasks, :class:`TrajectoryTable`: any ``fn(t) -> (q_des, q_des_dot)``
  tabulated on the control grid t_k = k Ts (:func:`tabulate`); a formation of a plan may
  follow such a table instead of its path and schedule, and the env step then reads row k
  at step k, i.e. fn(k Ts) exactly. :func:`waypoint_trajectory` builds such an fn: a C1
  cubic Hermite (Catmull-Rom) spline through centroid waypoints, the heading along it as
  above, shapes keyframed with the quintic smoothstep, every rate analytic.

Submodules (everything public is re-exported here: import from ``formation_env.planning``):

* :mod:`~formation_env.planning.constants`: constants shared with the kernels (numpy-free).
* :mod:`~formation_env.planning._args`: the argument checks (arrays, times, batch sizes, seeds).
* :mod:`~formation_env.planning.paths`: :class:`SinusoidPath`, the centroid path and heading.
* :mod:`~formation_env.planning.shapes`: :class:`ShapeSchedule`, :func:`paper_schedule`, PAPER_*.
* :mod:`~formation_env.planning.plans`: :class:`FormationPlan`, :class:`TrajectoryTable`, :class:`PlanTable`.
* :mod:`~formation_env.planning.trajectories`: :func:`tabulate`, :func:`waypoint_trajectory`.
* :mod:`~formation_env.planning.families`: the paper/circle/lemniscate/line plans, :func:`random_plan`.
* :mod:`~formation_env.planning.registry`: :data:`PLANS` (the registry), :func:`make_plan`.
* :mod:`~formation_env.planning.kernels`: the compiled formulas (numba; imported lazily).
"""

from __future__ import annotations

from formation_env.planning.cluster import ClusterPlan
from formation_env.planning.constants import FAMILIES, MIN_PATH_SPEED

# Private, re-exported only because tests/test_throughput_round2.py reads them as
# formation_env.planning._X (random_plan's draw layout and family constants):
from formation_env.planning.families import _L_DIR as _L_DIR
from formation_env.planning.families import _L_FAMILY as _L_FAMILY
from formation_env.planning.families import _L_PHASE as _L_PHASE
from formation_env.planning.families import _L_RADIUS as _L_RADIUS
from formation_env.planning.families import _L_RATIO as _L_RATIO
from formation_env.planning.families import _L_ROT as _L_ROT
from formation_env.planning.families import _L_SCALE as _L_SCALE
from formation_env.planning.families import _L_SCHEDULE as _L_SCHEDULE
from formation_env.planning.families import _L_SIZE as _L_SIZE
from formation_env.planning.families import _L_SMOOTH as _L_SMOOTH
from formation_env.planning.families import _L_SPEED as _L_SPEED
from formation_env.planning.families import _L_START as _L_START
from formation_env.planning.families import _LEMNISCATE_CURVATURE as _LEMNISCATE_CURVATURE
from formation_env.planning.families import _LEMNISCATE_RATIO as _LEMNISCATE_RATIO
from formation_env.planning.families import _MIN_SPEED_FRACTION as _MIN_SPEED_FRACTION
from formation_env.planning.families import _PLAN_STEP as _PLAN_STEP
from formation_env.planning.families import _SMOOTH_FREQ as _SMOOTH_FREQ
from formation_env.planning.families import _SMOOTH_SLOPE as _SMOOTH_SLOPE
from formation_env.planning.families import _SMOOTH_TERMS as _SMOOTH_TERMS
from formation_env.planning.families import circle_plan, lemniscate_plan, line_plan, paper_plan, random_plan
from formation_env.planning.paths import SinusoidPath
from formation_env.planning.plans import GRID_SNAP, FormationPlan, PlanTable, TrajectoryTable
from formation_env.planning.registry import PLAN_NAMES, PLANS, make_plan
from formation_env.planning.shapes import (
    PAPER_DURATION,
    PAPER_SHAPES,
    PAPER_SWITCH_TIMES,
    ShapeSchedule,
    paper_schedule,
)
from formation_env.planning.trajectories import WaypointTrajectory, tabulate, waypoint_trajectory

__all__ = [
    "FAMILIES",
    "GRID_SNAP",
    "MIN_PATH_SPEED",
    "PAPER_DURATION",
    "PAPER_SHAPES",
    "PAPER_SWITCH_TIMES",
    "PLAN_NAMES",
    "PLANS",
    "ClusterPlan",
    "FormationPlan",
    "PlanTable",
    "ShapeSchedule",
    "SinusoidPath",
    "TrajectoryTable",
    "WaypointTrajectory",
    "circle_plan",
    "lemniscate_plan",
    "line_plan",
    "make_plan",
    "paper_plan",
    "paper_schedule",
    "random_plan",
    "tabulate",
    "waypoint_trajectory",
]
