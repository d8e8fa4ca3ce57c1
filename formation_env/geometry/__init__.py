"""Formation layer: the formation definition, q = K(x) and its Jacobian (eqs. 3-5).

- :mod:`~formation_env.geometry.triangle`: the paper's three-robot formation, batched numpy API
  (validation, degeneracy); its functions are re-exported here;
- :mod:`~formation_env.geometry.kernels`: the compiled K, K^-1, J^-1 (numba, imported lazily);
- :mod:`~formation_env.geometry.constants`: the degeneracy thresholds both share.
"""

from formation_env.geometry.cluster import (
    column,
    forward_n,
    hull_order,
    inverse_jacobian_n,
    inverse_n,
    jacobian_n,
    line_abreast,
    num_robots,
    regular_polygon,
    wedge,
)
from formation_env.geometry.constants import MIN_DISTANCE, MIN_SIN_BETA
from formation_env.geometry.triangle import (
    degenerate_mask,
    forward,
    infeasible_shape_mask,
    inverse,
    inverse_jacobian,
    jacobian,
    orientation,
    wrap_angle,
)

#: Robots in the paper's formation (the triangle of Section III-A).
NUM_ROBOTS = 3

__all__ = [
    "MIN_DISTANCE",
    "MIN_SIN_BETA",
    "NUM_ROBOTS",
    "column",
    "degenerate_mask",
    "forward",
    "forward_n",
    "hull_order",
    "infeasible_shape_mask",
    "inverse",
    "inverse_jacobian",
    "inverse_jacobian_n",
    "inverse_n",
    "jacobian",
    "jacobian_n",
    "line_abreast",
    "num_robots",
    "orientation",
    "regular_polygon",
    "wedge",
    "wrap_angle",
]
