"""Control layer (Section III-B): the formation controller of eq. 6, the conversion of
formation velocities to robot velocities (J^-1 and eq. 2), and the multi-layer controller
that stacks it on a compensation layer (Fig. 1).

- :mod:`~formation_env.control.law`: :class:`FormationController` (eq. 6), ``formation_error``,
  ``robot_velocities``;
- :mod:`~formation_env.control.multilayer`: :class:`MultiLayerController`, the v_d differentiator;
- :mod:`~formation_env.control.kernels`: their compiled implementation (numba).
"""

from formation_env.control.law import FormationController, formation_error, robot_velocities
from formation_env.control.multilayer import LayerSignals, MultiLayerController, VelocityDifferentiator

__all__ = ["FormationController", "LayerSignals", "MultiLayerController", "VelocityDifferentiator",
           "formation_error", "robot_velocities"]
