"""On-line Planning Layer (the paper's Fig. 1, between off-line planning and the control
layer): planners that change the formation's references while it runs, to react to
obstacles (:mod:`formation_env.obstacles`).

* :data:`ONLINE_PLANNERS` (``none``, ``scheduled``, ``reactive``), :class:`OnlinePlanner`;
* :class:`ReactivePlanner`: the reactive planner's settings;
* :func:`column_shape`: the column they narrow R robots to;
* :mod:`~formation_env.online.kernels`: the compiled rule (numba; imported lazily).
"""

from __future__ import annotations

from formation_env.online.planners import ONLINE_PLANNERS, OnlinePlanner, ReactivePlanner, column_shape

__all__ = ["ONLINE_PLANNERS", "OnlinePlanner", "ReactivePlanner", "column_shape"]
