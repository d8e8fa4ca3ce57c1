"""Constants the planning layer shares with its compiled kernels.

Pure Python (no numpy, no numba): :mod:`formation_env.planning.kernels` compiles these in
and the numpy side (:mod:`formation_env.planning`) checks against the same values, so each
is defined once, here.
"""

#: Below this centroid speed [m/s] the desired heading psiFd is considered undefined.
MIN_PATH_SPEED = 1e-6

#: Path families :func:`~formation_env.planning.random_plan` draws from.
FAMILIES = ("circle", "lemniscate", "line", "smooth")
#: Each family's code in the compiled kernels (``random_plan_rows``): its index in FAMILIES.
CIRCLE = FAMILIES.index("circle")
LEMNISCATE = FAMILIES.index("lemniscate")
LINE = FAMILIES.index("line")
SMOOTH = FAMILIES.index("smooth")
