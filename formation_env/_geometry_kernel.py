"""Compiled formation geometry (eqs. 3-5 and J^-1), one formation per call.

The scalar functions here are the only implementation of K, K^-1 and J^-1: the numpy API
of :mod:`formation_env.geometry` loops them over a batch, and the environment's step kernel
(:mod:`formation_env._step_kernel`) calls them inline. Conventions and derivations: see
:mod:`formation_env.geometry`. Imported lazily (numba).
"""

from __future__ import annotations

import math

import numba as nb

from formation_env.geometry import MIN_DISTANCE, MIN_SIN_BETA

_jit = nb.njit(cache=True, inline="always")


@_jit
def wrap(angle):  # pragma: no cover - compiled
    """Angle [rad] wrapped into [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@_jit
def forward(x0, y0, x1, y1, x2, y2):  # pragma: no cover - compiled
    """K (eqs. 3-4): robot points (m) to (xF, yF, psiF, pF, qF, betaF). betaF is
    atan2(|d2 x d3|, d2 . d3), eq. 4's arccos without its domain and precision trouble."""
    d2x, d2y = x1 - x0, y1 - y0
    d3x, d3y = x2 - x0, y2 - y0
    cross = d2x * d3y - d2y * d3x
    dot = d2x * d3x + d2y * d3y
    return ((x0 + x1 + x2) / 3.0, (y0 + y1 + y2) / 3.0,
            math.atan2(-(d2x + d3x), -(d2y + d3y)),  # eq. 3: 2/3 x1 - 1/3 (x2 + x3) = -(d2 + d3)/3
            math.hypot(d2x, d2y), math.hypot(d3x, d3y), math.atan2(abs(cross), dot))


@_jit
def degenerate(x0, y0, x1, y1, x2, y2):  # pragma: no cover - compiled
    """Coincident (< MIN_DISTANCE) or collinear (|sin beta| < MIN_SIN_BETA) robots."""
    d2x, d2y = x1 - x0, y1 - y0
    d3x, d3y = x2 - x0, y2 - y0
    p, q, r = math.hypot(d2x, d2y), math.hypot(d3x, d3y), math.hypot(x2 - x1, y2 - y1)
    if p < MIN_DISTANCE or q < MIN_DISTANCE or r < MIN_DISTANCE:
        return True
    return abs(d2x * d3y - d2y * d3x) < MIN_SIN_BETA * max(p * q, MIN_DISTANCE * MIN_DISTANCE)


@_jit
def _local(p, q, beta):  # pragma: no cover - compiled
    """Median length m = 2 hF [m] and alpha = angle R2^R1M [rad] of eq. 5, with
    A, B = d2 + d3 in a frame with d2 along its first axis."""
    cb, sb = math.cos(beta), math.sin(beta)
    A, B = p + q * cb, q * sb
    return A, B, cb, sb, max(math.hypot(A, B), MIN_DISTANCE), math.atan2(B, A)


@_jit
def inverse(xf, yf, psi, p, q, beta):  # pragma: no cover - compiled
    """K^-1 (eq. 5): (xF, yF, psiF, pF, qF, betaF) to robot points (x1, y1, x2, y2, x3, y3),
    R1 -> R2 -> R3 counter-clockwise."""
    _, _, _, _, m, alpha = _local(p, q, beta)
    y_1 = m / 3.0  # 2/3 hF: R1 ahead of the centroid
    lx1, ly1 = -p * math.sin(alpha), y_1 - p * math.cos(alpha)
    lx2, ly2 = q * math.sin(beta - alpha), y_1 - q * math.cos(beta - alpha)
    c, s = math.cos(psi), math.sin(psi)  # clockwise rotation by psiF
    return (xf + y_1 * s, yf + y_1 * c, xf + lx1 * c + ly1 * s, yf - lx1 * s + ly1 * c,
            xf + lx2 * c + ly2 * s, yf - lx2 * s + ly2 * c)


@_jit
def inverse_jacobian(q, out):  # pragma: no cover - compiled
    """J^-1(q) = dx/dq of :func:`inverse` into ``out`` (6, 6): rows x = [x1 y1 x2 y2 x3 y3],
    columns q = [xF yF psiF pF qF betaF]; q is a (6,) array."""
    p, qq, beta = q[3], q[4], q[5]
    A, B, cb, sb, m, alpha = _local(p, qq, beta)
    m2 = m * m
    # partials of m and alpha w.r.t. (p, q, beta): dA = (1, cb, -q sb), dB = (0, sb, q cb)
    dA0, dA1, dA2 = 1.0, cb, -qq * sb
    dB0, dB1, dB2 = 0.0, sb, qq * cb
    dm0, dm1, dm2 = (A * dA0 + B * dB0) / m, (A * dA1 + B * dB1) / m, (A * dA2 + B * dB2) / m
    da0, da1, da2 = (A * dB0 - B * dA0) / m2, (A * dB1 - B * dA1) / m2, (A * dB2 - B * dA2) / m2
    sa, ca = math.sin(alpha), math.cos(alpha)
    sba, cba = math.sin(beta - alpha), math.cos(beta - alpha)
    y_1 = m / 3.0
    lx = (0.0, -p * sa, qq * sba)
    ly = (y_1, y_1 - p * ca, y_1 - qq * cba)
    # d(lx_i, ly_i)/d(p, q, beta) for robots 1, 2, 3
    dlx = ((0.0, 0.0, 0.0),
           (-sa - p * ca * da0, -p * ca * da1, -p * ca * da2),
           (qq * cba * (-da0), sba + qq * cba * (-da1), qq * cba * (1.0 - da2)))
    dly = ((dm0 / 3.0, dm1 / 3.0, dm2 / 3.0),
           (dm0 / 3.0 - ca + p * sa * da0, dm1 / 3.0 + p * sa * da1, dm2 / 3.0 + p * sa * da2),
           (dm0 / 3.0 + qq * sba * (-da0), dm1 / 3.0 - cba + qq * sba * (-da1),
            dm2 / 3.0 + qq * sba * (1.0 - da2)))
    c, s = math.cos(q[2]), math.sin(q[2])
    for i in range(3):
        r = 2 * i
        out[r, 0], out[r, 1] = 1.0, 0.0
        out[r + 1, 0], out[r + 1, 1] = 0.0, 1.0
        out[r, 2] = -lx[i] * s + ly[i] * c
        out[r + 1, 2] = -lx[i] * c - ly[i] * s
        for k in range(3):
            out[r, 3 + k] = dlx[i][k] * c + dly[i][k] * s
            out[r + 1, 3 + k] = -dlx[i][k] * s + dly[i][k] * c


# ------------------------------------------------------------------ batch loops (numpy API)
@nb.njit(cache=True)
def map_batch(inverse_map, x, out):  # pragma: no cover - compiled
    """out[n] = K(x[n]) (inverse_map False) or K^-1(x[n]) (True), rows of 6."""
    for n in range(x.shape[0]):
        a = x[n]
        if inverse_map:
            r = inverse(a[0], a[1], a[2], a[3], a[4], a[5])
        else:
            r = forward(a[0], a[1], a[2], a[3], a[4], a[5])
        for j in range(6):
            out[n, j] = r[j]


@nb.njit(cache=True)
def inverse_jacobian_batch(q, out):  # pragma: no cover - compiled
    for n in range(q.shape[0]):
        inverse_jacobian(q[n], out[n])


@nb.njit(cache=True)
def degenerate_batch(x, out):  # pragma: no cover - compiled
    for n in range(x.shape[0]):
        out[n] = degenerate(x[n, 0], x[n, 1], x[n, 2], x[n, 3], x[n, 4], x[n, 5])
