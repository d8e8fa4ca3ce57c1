"""Compiled formation geometry (eqs. 3-5 and J^-1), one formation per call.

The scalar functions here are the only implementation of K, K^-1 and J^-1: the numpy API
of :mod:`formation_env.geometry` loops them over a batch, and the environment's step kernel
(:mod:`formation_env.envs.kernels`) calls them inline. Conventions and derivations: see
:mod:`formation_env.geometry`. Imported lazily (numba).
"""

from __future__ import annotations

import math

import numpy as np

from formation_env._jit import inline, jit
from formation_env.geometry.constants import MIN_DISTANCE, MIN_SIN_BETA

# Divisions cost ~10x a multiply and the kernels are full of them: x / 3 is written
# x * _THIRD and a quotient by the same value is one reciprocal then multiplies.
_THIRD = 1.0 / 3.0


@inline
def norm2(x, y):  # pragma: no cover - compiled
    """sqrt(x^2 + y^2). Not math.hypot: that guards against overflow we cannot reach (metres)
    and costs ~10x more; it was the largest item of the env step after the trig calls."""
    return math.sqrt(x * x + y * y)


@inline
def wrap(angle):  # pragma: no cover - compiled
    """Angle [rad] wrapped into [-pi, pi); the identity there (the float modulo costs ~15 ns
    and is called five times per formation and step, so it is skipped when it can be)."""
    if -math.pi <= angle < math.pi:
        return angle
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


#: sin_cos's polynomials on [-pi/4, pi/4]: fdlibm's (Sun, 1993; musl's __sin, __cos)
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
# x = k pi/2 + r: pi/2's first 33 bits (k * _PIO2_1 is exact for |k| < 2^20) and the rest
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1, _PIO2_1T = 1.57079632673412561417e+00, 6.07710050650619224932e-11
_TO_INT = 1.5 / 2.220446049250313e-16  # adding and subtracting it rounds to an integer
#: |x| [rad] up to which :func:`sin_cos` is accurate (its reduction is exact up to 2^20 pi/2)
SIN_COS_MAX = 1.0e6


@inline
def sin_cos(x):  # pragma: no cover - compiled
    """(sin x, cos x) for |x| < SIN_COS_MAX [rad], absolute error < 2.3e-16 (libm's to
    within 1 ulp of 1; the same value as libm's for ~87 % of headings, not bit for bit).
    No call and no branch (selects only), so a loop of them vectorises: ~7x faster than
    libm's sin and cos for a block of headings (the integrator's first stage). NaN and
    inf give NaN, as libm; beyond SIN_COS_MAX the caller uses libm. The bound is absolute:
    near a zero of sin or cos (x near k pi/2) the relative error reaches ~6e-11 (pi/2's
    tail beyond 86 bits is dropped), and sin(-0.0) is +0.0."""
    fn = (x * _INV_PIO2 + _TO_INT) - _TO_INT  # k = round(x / (pi/2)), as a float
    r = (x - fn * _PIO2_1) - fn * _PIO2_1T  # |r| <= pi/4 (+ rounding)
    z = r * r
    w = z * z
    sin_r = r + z * r * (_S1 + z * (_S2 + z * (_S3 + z * _S4) + z * w * (_S5 + z * _S6)))
    poly = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
    half = 0.5 * z
    one = 1.0 - half
    cos_r = one + (((1.0 - one) - half) + z * poly)  # 1 - z/2 + ..., its rounding recovered
    q = fn - 4.0 * math.floor(fn * 0.25)  # k mod 4, exactly: the quadrant
    odd = (q == 1.0) | (q == 3.0)
    a = cos_r if odd else sin_r
    b = sin_r if odd else cos_r
    return (-a if q >= 2.0 else a), (-b if (q == 1.0) | (q == 2.0) else b)


#: |e| below this: :func:`small_angle_cos_sin` sums Taylor series (the first omitted terms
#: are < 3e-21 relative there, far below float64's 1.1e-16)
SMALL_ANGLE = 0.25


@inline
def small_angle_cos_sin(e):  # pragma: no cover - compiled
    """(cos e, sin e) for |e| < SMALL_ANGLE [rad]: their Taylor series to e^14 and e^13 in
    Horner form, ~14 multiply-adds (the reciprocals are constants, folded when compiled)
    instead of a libm sincos (several times the cost). For the sensor noise on a heading:
    cos(psi + e), sin(psi + e) are then one rotation of the integrator's (cos psi, sin psi)."""
    e2 = e * e
    s = 1.0 - e2 * (1.0 / 156.0)
    for k in (110.0, 72.0, 42.0, 20.0, 6.0):  # unrolled when compiled (a literal tuple)
        s = 1.0 - e2 * (1.0 / k) * s
    c = 1.0 - e2 * (1.0 / 182.0)
    for k in (132.0, 90.0, 56.0, 30.0, 12.0, 2.0):
        c = 1.0 - e2 * (1.0 / k) * c
    return c, e * s


@inline
def forward(x0, y0, x1, y1, x2, y2):  # pragma: no cover - compiled
    """K (eqs. 3-4): robot points (m) to (xF, yF, psiF, pF, qF, betaF). betaF is
    atan2(|d2 x d3|, d2 . d3), eq. 4's arccos without its domain and precision trouble."""
    return forward_trig(x0, y0, x1, y1, x2, y2)[:6]


@inline
def forward_trig(x0, y0, x1, y1, x2, y2):  # pragma: no cover - compiled
    """:func:`forward`, then cos, sin of betaF and of psiF, from the same sides (no trig
    call; J^-1 at the measured formation needs them)."""
    d2x, d2y = x1 - x0, y1 - y0
    d3x, d3y = x2 - x0, y2 - y0
    cross = d2x * d3y - d2y * d3x
    dot = d2x * d3x + d2y * d3y
    X, Y = -(d2x + d3x), -(d2y + d3y)  # eq. 3: 2/3 x1 - 1/3 (x2 + x3) = -(d2 + d3)/3
    p, q = norm2(d2x, d2y), norm2(d3x, d3y)
    ipq = 1.0 / max(p * q, MIN_DISTANCE * MIN_DISTANCE)
    ir = 1.0 / max(norm2(X, Y), MIN_DISTANCE)
    return ((x0 + x1 + x2) * _THIRD, (y0 + y1 + y2) * _THIRD, math.atan2(X, Y), p, q,
            math.atan2(abs(cross), dot), dot * ipq, abs(cross) * ipq, Y * ir, X * ir)


@inline
def degenerate(x0, y0, x1, y1, x2, y2):  # pragma: no cover - compiled
    """Coincident (< MIN_DISTANCE) or collinear (|sin beta| < MIN_SIN_BETA) robots."""
    d2x, d2y = x1 - x0, y1 - y0
    d3x, d3y = x2 - x0, y2 - y0
    # squared side lengths: one square root instead of three
    p2, q2 = d2x * d2x + d2y * d2y, d3x * d3x + d3y * d3y
    r2 = (x2 - x1) * (x2 - x1) + (y2 - y1) * (y2 - y1)
    tiny = MIN_DISTANCE * MIN_DISTANCE
    if p2 < tiny or q2 < tiny or r2 < tiny:
        return True
    return abs(d2x * d3y - d2y * d3x) < MIN_SIN_BETA * max(math.sqrt(p2 * q2), tiny)


@inline
def _local(p, q, cb, sb):  # pragma: no cover - compiled
    """The triangle in its own frame (eq. 5), from pF, qF and cos, sin of betaF: with A, B =
    d2 + d3 in a frame where d2 lies along the first axis, the median length m = 2 hF =
    |(A, B)| [m] and alpha = angle R2^R1M = atan2(B, A), returned as its sine and cosine
    (B / m, A / m: no trig call); also sin, cos of beta - alpha."""
    A, B = p + q * cb, q * sb
    m = max(norm2(A, B), MIN_DISTANCE)
    im = 1.0 / m
    sa, ca = B * im, A * im
    return A, B, cb, sb, m, sa, ca, sb * ca - cb * sa, cb * ca + sb * sa


@inline
def inverse(xf, yf, psi, p, q, beta):  # pragma: no cover - compiled
    """K^-1 (eq. 5): (xF, yF, psiF, pF, qF, betaF) to robot points (x1, y1, x2, y2, x3, y3),
    R1 -> R2 -> R3 counter-clockwise."""
    return inverse_cs(xf, yf, math.cos(psi), math.sin(psi), p, q, beta)


@inline
def inverse_cs(xf, yf, c, s, p, q, beta):  # pragma: no cover - compiled
    """:func:`inverse` with psiF given as (cos, sin) (the planner knows them without trig)."""
    _, _, _, _, m, sa, ca, sba, cba = _local(p, q, math.cos(beta), math.sin(beta))
    y_1 = m * _THIRD  # 2/3 hF: R1 ahead of the centroid
    lx1, ly1 = -p * sa, y_1 - p * ca
    lx2, ly2 = q * sba, y_1 - q * cba
    # clockwise rotation by psiF
    return (xf + y_1 * s, yf + y_1 * c, xf + lx1 * c + ly1 * s, yf - lx1 * s + ly1 * c,
            xf + lx2 * c + ly2 * s, yf - lx2 * s + ly2 * c)


@inline
def inverse_jacobian_apply(q, qd):  # pragma: no cover - compiled
    """x_dot = J^-1(q) qd, J^-1 = dx/dq of :func:`inverse` (Section III-A), without forming
    the matrix: q, qd (6,) arrays [xF yF psiF pF qF betaF]; returns (x1', y1', ..., y3')."""
    return inverse_jacobian_apply_cs(q, qd, math.cos(q[5]), math.sin(q[5]), math.cos(q[2]), math.sin(q[2]))


@inline
def inverse_jacobian_apply_cs(q, qd, cb, sb, c, s):  # pragma: no cover - compiled
    """:func:`inverse_jacobian_apply` with cos, sin of betaF (cb, sb) and of psiF (c, s)
    given (:func:`forward_trig` has them)."""
    p, qq = q[3], q[4]
    A, B, _, _, m, sa, ca, sba, cba = _local(p, qq, cb, sb)
    # partials of m and alpha along qd's shape part: dA = (1, cb, -q sb) . dS, dB = (0, sb, q cb) . dS
    dA = qd[3] + cb * qd[4] - qq * sb * qd[5]
    dB = sb * qd[4] + qq * cb * qd[5]
    im = 1.0 / m
    dm3 = (A * dA + B * dB) * im * _THIRD  # dm / 3
    da = (A * dB - B * dA) * im * im
    y_1 = m * _THIRD
    # local offsets (lx_i, ly_i) of the robots and their rates along qd (eq. 5 differentiated)
    lx1, ly1 = -p * sa, y_1 - p * ca
    lx2, ly2 = qq * sba, y_1 - qq * cba
    dlx1 = -sa * qd[3] - p * ca * da
    dly1 = dm3 - ca * qd[3] + p * sa * da
    dlx2 = sba * qd[4] + qq * cba * (qd[5] - da)
    dly2 = dm3 - cba * qd[4] + qq * sba * (qd[5] - da)
    w = qd[2]  # rotation rate: d/dpsi (l c + ..) = (-lx s + ly c, -lx c - ly s)
    return (qd[0] + y_1 * c * w + dm3 * s, qd[1] - y_1 * s * w + dm3 * c,
            qd[0] + (-lx1 * s + ly1 * c) * w + dlx1 * c + dly1 * s,
            qd[1] + (-lx1 * c - ly1 * s) * w - dlx1 * s + dly1 * c,
            qd[0] + (-lx2 * s + ly2 * c) * w + dlx2 * c + dly2 * s,
            qd[1] + (-lx2 * c - ly2 * s) * w - dlx2 * s + dly2 * c)


@inline
def inverse_jacobian(q, out):  # pragma: no cover - compiled
    """J^-1(q) into ``out`` (6, 6), column k = J^-1 e_k (rows x = [x1 y1 x2 y2 x3 y3],
    columns q = [xF yF psiF pF qF betaF])."""
    e = np.zeros(6)
    for k in range(6):
        e[:] = 0.0
        e[k] = 1.0
        col = inverse_jacobian_apply(q, e)
        for r in range(6):
            out[r, k] = col[r]



# ------------------------------------------------------------------ followers (R > 3 robots)
# Robot k >= 4 of an R-robot formation stands at d_k = (lateral, longitudinal) [m] in the
# leading triangle's frame (formation_env.geometry.cluster): x_k = c + Rot(psiF) d_k,
# Rot = [[cos, sin], [-sin, cos]] (c, s: cos psiF, sin psiF). The env's step uses these;
# geometry.cluster's numpy functions are the reference they are tested against.
@inline
def follower_offset(c, s, dx, dy):  # pragma: no cover - compiled
    """d_k = Rot(psiF)^T (x_k - centroid) from (dx, dy) = x_k - centroid [m]."""
    return c * dx - s * dy, s * dx + c * dy


@inline
def follower_point(xf, yf, c, s, lat, lon):  # pragma: no cover - compiled
    """x_k = centroid + Rot(psiF) d_k [m] (the inverse of :func:`follower_offset`)."""
    return xf + lat * c + lon * s, yf - lat * s + lon * c


@inline
def follower_rate(c, s, lat, lon, vx, vy, w, lat_dot, lon_dot):  # pragma: no cover - compiled
    """x_k' [m/s] = J^-1's follower rows applied to q_dot: the centroid's (vx, vy), the
    frame's turn w = psiF' (dRot/dpsiF d_k) and d_k' = (lat_dot, lon_dot) rotated."""
    return (vx + (-lat * s + lon * c) * w + c * lat_dot + s * lon_dot,
            vy + (-lat * c - lon * s) * w - s * lat_dot + c * lon_dot)

# ------------------------------------------------------------------ batch loops (numpy API)
@jit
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


@jit
def inverse_jacobian_batch(q, out):  # pragma: no cover - compiled
    for n in range(q.shape[0]):
        inverse_jacobian(q[n], out[n])


@jit
def degenerate_batch(x, out):  # pragma: no cover - compiled
    for n in range(x.shape[0]):
        out[n] = degenerate(x[n, 0], x[n, 1], x[n, 2], x[n, 3], x[n, 4], x[n, 5])
