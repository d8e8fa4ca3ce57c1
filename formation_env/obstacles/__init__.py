"""Obstacles: the environment the paper's on-line planning layer reacts to (Fig. 1).

- :mod:`~formation_env.obstacles.field`: :class:`Obstacles`, circles and wall segments as
  data, with distance, clearance, lidar and K-nearest queries (numpy API, batched);
- :mod:`~formation_env.obstacles.kernels`: the compiled per-point geometry (numba, lazily);
- :mod:`~formation_env.obstacles.constants`: the limits and kind codes both share.

Not yet in the environment: no scenario places obstacles and no step checks them (issue
16 builds the scenarios, the on-line planning layer and its action layers on this).
"""

from formation_env.obstacles.constants import CIRCLE, MIN_LENGTH, MIN_RADIUS, NO_OBSTACLE, SEGMENT
from formation_env.obstacles.field import Obstacles

__all__ = ["CIRCLE", "MIN_LENGTH", "MIN_RADIUS", "NO_OBSTACLE", "SEGMENT", "Obstacles"]
