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

#: A robot's footprint radius [m] for obstacle contact: half the env's default
#: robot-robot collision distance (0.3 m between two robots' points), so "two robots
#: touch" and "a robot touches an obstacle" use the same body. (A Pioneer 3-DX is ~0.5 m
#: across; the paper's 1 m formation would not fit it. The env's choice, not the paper's.)
ROBOT_RADIUS = 0.15
#: The shapes the on-line planners move between, [pF (m), qF (m), betaF (rad)]: the
#: paper's nominal triangle (Section V) and a column (R2, R3 behind R1 nearly on one line,
#: 0.6 m apart: twice the robot-robot collision distance; betaF = 0.2 rad keeps J^-1 far
#: from its singularity at betaF = 0). A convex blend of the two is always a triangle.
NOMINAL_SHAPE = (1.0, 1.0, 1.0471975511965976)  # pi / 3
COLUMN_SHAPE = (0.6, 1.2, 0.2)
#: [m] a robot's footprint closer than this to an obstacle costs reward
#: (RewardWeights.proximity), linearly from 0 here to the full weight at contact.
PROXIMITY_RANGE = 0.5
