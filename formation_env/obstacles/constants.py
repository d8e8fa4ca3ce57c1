"""Limits the obstacle geometry's numpy side and its compiled kernels share (plain floats:
both sides import this, neither imports the other for it)."""

#: Circles smaller than this radius [m] are refused (a point obstacle has no normal).
MIN_RADIUS = 1e-6
#: Wall segments shorter than this [m] are refused (their direction is undefined).
MIN_LENGTH = 1e-6
#: |cross(ray, wall)| below this (unit ray, wall direction normalised): parallel.
PARALLEL = 1e-12
#: Obstacle kinds, as :func:`formation_env.obstacles.kernels.nearest_obstacle` reports them.
NO_OBSTACLE, CIRCLE, SEGMENT = -1, 0, 1
