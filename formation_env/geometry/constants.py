"""Thresholds the formation geometry's numpy side and its compiled kernels share (plain
floats: both sides import this, neither imports the other for it)."""

#: Two robots closer than this [m] count as coincident.
MIN_DISTANCE = 1e-6
#: |sin(betaF)| below this counts as collinear (J^-1 and the shape angle are singular there).
MIN_SIN_BETA = 1e-6
