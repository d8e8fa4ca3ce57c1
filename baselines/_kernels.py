"""Compiled layers of the paper's controller, one formation per call: control layer (eq. 6),
conversion to robot velocities (J^-1 and eq. 2), v_d differentiation, and dynamic
compensation (eqs. 9-10).

These scalar functions are the only implementation: the classes of
:mod:`baselines.control_layer`, :mod:`baselines.multilayer` and :mod:`baselines.compensation`
loop them over a batch (their docstrings give the equations and the reasons), and the
environment's step kernel (:mod:`formation_env._step_kernel`) calls them inline for the
compensation and residual action layers. Row arguments are per-formation views.
Imported lazily (numba).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from formation_env._geometry_kernel import inverse_jacobian, wrap

_jit = nb.njit(cache=True, inline="always")

# compensator kinds (baselines.compensation.COMPENSATORS, in that order)
NONE, FIXED, ADAPTIVE = 0, 1, 2


@_jit
def formation_error(q_des, q, err):  # pragma: no cover - compiled
    """err = q_des - q (6,) with the heading difference wrapped to [-pi, pi)."""
    for j in range(6):
        err[j] = q_des[j] - q[j]
    err[2] = wrap(err[2])


@_jit
def control_law(q, q_des, q_des_dot, kappa, sat, q_dot_ref):  # pragma: no cover - compiled
    """Eq. 6: q_dot_ref = q_des_dot + clip(kappa q_err, -sat, sat) (sat = inf: no
    saturation); q_err is left in q_dot_ref's place first."""
    formation_error(q_des, q, q_dot_ref)
    for j in range(6):
        fb = min(max(kappa[j] * q_dot_ref[j], -sat[j]), sat[j])
        q_dot_ref[j] = q_des_dot[j] + fb


@_jit
def robot_velocities(q, q_dot_ref, psi, a, jinv, v_d):  # pragma: no cover - compiled
    """x_dot = J^-1(q) q_dot_ref, then eq. 2 per robot i: u_d = cos psi x' + sin psi y',
    w_d = (-sin psi x' + cos psi y') / a_i, into v_d (3, 2). jinv: (6, 6) scratch."""
    inverse_jacobian(q, jinv)
    for i in range(3):
        xd = yd = 0.0
        for k in range(6):
            xd += jinv[2 * i, k] * q_dot_ref[k]
            yd += jinv[2 * i + 1, k] * q_dot_ref[k]
        c, s = math.cos(psi[i]), math.sin(psi[i])
        v_d[i, 0] = c * xd + s * yd
        v_d[i, 1] = (-s * xd + c * yd) / a[i]


@_jit
def differentiate(v_d, prev, dt, clip, rate):  # pragma: no cover - compiled
    """Backward difference (v_d - prev) / dt clipped to +-clip, 0 where prev is NaN (first
    step after a reset); then prev = v_d. All (3, 2)."""
    for i in range(3):
        for j in range(2):
            r = (v_d[i, j] - prev[i, j]) / dt
            rate[i, j] = 0.0 if math.isnan(r) else min(max(r, -clip[j]), clip[j])
            prev[i, j] = v_d[i, j]


@_jit
def regressor(v_d, v_d_dot, v, gains, G):  # pragma: no cover - compiled
    """G (2, 6) of one robot, eq. 9 = G theta^: sigma = v_d_dot + T(v_d - v), T(e) =
    l tanh(k / l e); gains = [k_u, k_w, l_u, l_w]; v_d, v_d_dot, v: (2,)."""
    u_d, w_d, u, w = v_d[0], v_d[1], v[0], v[1]
    G[:] = 0.0
    G[0, 0] = v_d_dot[0] + gains[2] * math.tanh(gains[0] / gains[2] * (u_d - u))
    G[0, 2] = -w_d * w
    G[0, 3] = u_d
    G[1, 1] = v_d_dot[1] + gains[3] * math.tanh(gains[1] / gains[3] * (w_d - w))
    G[1, 2] = u_d * w - u * w_d
    G[1, 4] = u * w_d
    G[1, 5] = w_d


@_jit
def compensate(kind, theta, theta0, adapt, v_d, v_d_dot, v, dt, gains, G, v_ref):  # pragma: no cover
    """The compensation layer of one formation into v_ref (3, 2): v_d ("none"), eq. 9 with
    theta^ (3, 6) ("fixed"), or eq. 9 then the normalised, projected update of eq. 10
    ("adaptive", see AdaptiveCompensation). adapt = [gamma (6), leak = gamma Gamma (6),
    floor (6), box]; theta0 (3, 6): the initial estimates (centre of the box). G: (2, 6)
    scratch."""
    for i in range(3):
        if kind == NONE:
            v_ref[i, 0], v_ref[i, 1] = v_d[i, 0], v_d[i, 1]
            continue
        regressor(v_d[i], v_d_dot[i], v[i], gains, G)
        th = theta[i]
        for r in range(2):
            acc = 0.0
            for j in range(6):
                acc += G[r, j] * th[j]
            v_ref[i, r] = acc
        if kind != ADAPTIVE:
            continue
        eu, ew = v_d[i, 0] - v[i, 0], v_d[i, 1] - v[i, 1]
        norm = 1.0
        for j in range(6):
            norm += dt * adapt[j] * (G[0, j] * G[0, j] + G[1, j] * G[1, j])
        box = adapt[18]
        for j in range(6):
            grad = G[0, j] * eu + G[1, j] * ew  # G^T v_err
            t = (th[j] + dt * adapt[j] * grad / norm) / (1.0 + dt * adapt[6 + j])
            t = max(t, adapt[12 + j])
            mag = abs(theta0[i, j])
            if j == 2 or j == 4:  # th3, th5 may change sign
                span = box * max(mag, 0.05)
                t = min(max(t, -span), span)
            else:
                t = min(max(t, mag / box), mag * box)
            th[j] = t


# ------------------------------------------------------------------ batch loops (numpy API)
@nb.njit(cache=True)
def error_batch(q_des, q, out):  # pragma: no cover - compiled
    for n in range(q.shape[0]):
        formation_error(q_des[n], q[n], out[n])


@nb.njit(cache=True)
def control_batch(q, q_des, q_des_dot, kappa, sat, out):  # pragma: no cover - compiled
    for n in range(q.shape[0]):
        control_law(q[n], q_des[n], q_des_dot[n], kappa, sat, out[n])


@nb.njit(cache=True)
def velocities_batch(q, q_dot_ref, psi, a, out):  # pragma: no cover - compiled
    jinv = np.empty((6, 6))
    for n in range(q.shape[0]):
        robot_velocities(q[n], q_dot_ref[n], psi[n], a[n], jinv, out[n])


@nb.njit(cache=True)
def differentiate_batch(v_d, prev, dt, clip, rate):  # pragma: no cover - compiled
    for n in range(v_d.shape[0]):
        differentiate(v_d[n], prev[n], dt, clip, rate[n])


@nb.njit(cache=True)
def regressor_batch(v_d, v_d_dot, v, gains, G):  # pragma: no cover - compiled
    """v_d, v_d_dot, v: (M, 2); G: (M, 2, 6)."""
    for m in range(v_d.shape[0]):
        regressor(v_d[m], v_d_dot[m], v[m], gains, G[m])


@nb.njit(cache=True)
def compensate_batch(kind, theta, theta0, adapt, v_d, v_d_dot, v, dt, gains, v_ref):  # pragma: no cover
    G = np.empty((2, 6))
    for n in range(v_d.shape[0]):
        compensate(kind, theta[n], theta0[n], adapt, v_d[n], v_d_dot[n], v[n], dt, gains, G, v_ref[n])
