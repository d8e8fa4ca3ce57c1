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

import numpy as np

from formation_env._geometry_kernel import inverse_jacobian_apply_cs, wrap
from formation_env._jit import inline, jit

# compensator kinds (baselines.compensation.COMPENSATORS, in that order)
NONE, FIXED, ADAPTIVE = 0, 1, 2


@inline
def formation_error(q_des, q, err):  # pragma: no cover - compiled
    """err = q_des - q (6,) with the heading difference wrapped to [-pi, pi)."""
    for j in range(6):
        err[j] = q_des[j] - q[j]
    err[2] = wrap(err[2])


@inline
def control_law(q_err, q_des_dot, kappa, sat, q_dot_ref):  # pragma: no cover - compiled
    """Eq. 6: q_dot_ref = q_des_dot + clip(kappa q_err, -sat, sat) (sat = inf: no
    saturation); q_err from :func:`formation_error`."""
    for j in range(6):
        q_dot_ref[j] = q_des_dot[j] + min(max(kappa[j] * q_err[j], -sat[j]), sat[j])


@inline
def robot_velocities(q, q_trig, q_dot_ref, cpsi, spsi, a, v_d):  # pragma: no cover - compiled
    """x_dot = J^-1(q) q_dot_ref, then eq. 2 per robot i: u_d = cos psi x' + sin psi y',
    w_d = (-sin psi x' + cos psi y') / a_i, into v_d (3, 2); q_trig: cos, sin of betaF and
    of psiF; cpsi, spsi (3,): cos and sin of the robots' headings."""
    cb, sb, c, s = q_trig
    xd = inverse_jacobian_apply_cs(q, q_dot_ref, cb, sb, c, s)
    for i in range(3):
        c, s = cpsi[i], spsi[i]
        v_d[i, 0] = c * xd[2 * i] + s * xd[2 * i + 1]
        v_d[i, 1] = (-s * xd[2 * i] + c * xd[2 * i + 1]) / a[i]


@inline
def differentiate(v_d, prev, dt, clip, rate):  # pragma: no cover - compiled
    """Backward difference (v_d - prev) / dt clipped to +-clip, 0 where prev is NaN (first
    step after a reset); then prev = v_d. All (3, 2)."""
    rate_dt = 1.0 / dt
    for i in range(3):
        for j in range(2):
            r = (v_d[i, j] - prev[i, j]) * rate_dt
            rate[i, j] = 0.0 if math.isnan(r) else min(max(r, -clip[j]), clip[j])
            prev[i, j] = v_d[i, j]


@inline
def _tanh(x):  # pragma: no cover - compiled
    """tanh x as (e - 1) / (e + 1), e = exp(2x), x capped at 20 (tanh is 1 there in float64):
    error < 3e-16, a little cheaper than math.tanh."""
    e = math.exp(2.0 * min(x, 20.0))
    return (e - 1.0) / (e + 1.0)


@inline
def saturated(e, j, gains):  # pragma: no cover - compiled
    """T of eq. 9 for component j (0: u, 1: w) of a velocity error e: l_j tanh(k_j / l_j e),
    gains = [k_u, k_w, l_u, l_w]."""
    return gains[2 + j] * _tanh(gains[j] / gains[2 + j] * e)


@inline
def saturation(v_d, v, gains, sat):  # pragma: no cover - compiled
    """T(v_d - v) of eq. 9 for the three robots of a formation into sat (3, 2):
    [l_u tanh(k_u / l_u u_err), l_w tanh(k_w / l_w w_err)], gains = [k_u, k_w, l_u, l_w].
    A pass of its own: the tanh calls are the compensation layer's slowest part, and a
    loop of nothing else keeps several in flight (the env step runs it over all formations
    before compensating)."""
    for i in range(3):
        for j in range(2):
            sat[i, j] = saturated(v_d[i, j] - v[i, j], j, gains)


@inline
def regressor(v_d, v_d_dot, v, sat):  # pragma: no cover - compiled
    """The nonzero entries of one robot's G (2, 6), eq. 9 = G theta^:

        G = [[s_u, 0,   -w_d w,        u_d, 0,     0  ],
             [0,   s_w, u_d w - u w_d, 0,   u w_d, w_d]],

    s = v_d_dot + T(v_d - v); v_d, v_d_dot, v, sat = T(v_d - v): (2,).
    Returns (s_u, s_w, G02, G12, G03, G14, G15)."""
    u_d, w_d, u, w = v_d[0], v_d[1], v[0], v[1]
    return (v_d_dot[0] + sat[0], v_d_dot[1] + sat[1], -w_d * w, u_d * w - u * w_d, u_d, u * w_d, w_d)


@inline
def compensate(kind, theta, bounds, adapt, v_d, v_d_dot, v, sat, dt, v_ref):  # pragma: no cover
    """The compensation layer of one formation into v_ref (3, 2): v_d ("none"), eq. 9 with
    theta^ (3, 6) ("fixed"), or eq. 9 then the normalised, projected update of eq. 10
    ("adaptive", see AdaptiveCompensation; the command uses the estimates before the
    update). adapt = [gamma (6), leak = gamma Gamma (6)]; bounds (2, 3, 6): the projection
    box (floors included); sat (3, 2): :func:`saturation` of this formation. G's zeros are
    skipped, not multiplied; the update's divisions are reciprocals taken once."""
    # the implicit leakage factors 1 / (1 + Ts gamma Gamma)
    decay = (1.0 / (1.0 + dt * adapt[6]), 1.0 / (1.0 + dt * adapt[7]), 1.0 / (1.0 + dt * adapt[8]),
             1.0 / (1.0 + dt * adapt[9]), 1.0 / (1.0 + dt * adapt[10]), 1.0 / (1.0 + dt * adapt[11]))
    for i in range(3):
        if kind == NONE:
            v_ref[i, 0], v_ref[i, 1] = v_d[i, 0], v_d[i, 1]
            continue
        s_u, s_w, g02, g12, g03, g14, g15 = regressor(v_d[i], v_d_dot[i], v[i], sat[i])
        th = theta[i]
        v_ref[i, 0] = s_u * th[0] + g02 * th[2] + g03 * th[3]
        v_ref[i, 1] = s_w * th[1] + g12 * th[2] + g14 * th[4] + g15 * th[5]
        if kind != ADAPTIVE:
            continue
        eu, ew = v_d[i, 0] - v[i, 0], v_d[i, 1] - v[i, 1]
        # column j of G: its squared norm and G^T v_err
        col2 = (s_u * s_u, s_w * s_w, g02 * g02 + g12 * g12, g03 * g03, g14 * g14, g15 * g15)
        grad = (s_u * eu, s_w * ew, g02 * eu + g12 * ew, g03 * eu, g14 * ew, g15 * ew)
        norm = 1.0
        for j in range(6):
            norm += dt * adapt[j] * col2[j]
        step = dt / norm
        for j in range(6):
            t = (th[j] + step * adapt[j] * grad[j]) * decay[j]
            th[j] = min(max(t, bounds[0, i, j]), bounds[1, i, j])


# ------------------------------------------------------------------ batch loops (numpy API)
@jit
def error_batch(q_des, q, out):  # pragma: no cover - compiled
    for n in range(q.shape[0]):
        formation_error(q_des[n], q[n], out[n])


@jit
def control_batch(q, q_des, q_des_dot, kappa, sat, out):  # pragma: no cover - compiled
    err = np.empty(6)
    for n in range(q.shape[0]):
        formation_error(q_des[n], q[n], err)
        control_law(err, q_des_dot[n], kappa, sat, out[n])


@jit
def velocities_batch(q, q_dot_ref, psi, a, out):  # pragma: no cover - compiled
    for n in range(q.shape[0]):
        trig = math.cos(q[n, 5]), math.sin(q[n, 5]), math.cos(q[n, 2]), math.sin(q[n, 2])
        robot_velocities(q[n], trig, q_dot_ref[n], np.cos(psi[n]), np.sin(psi[n]), a[n], out[n])


@jit
def differentiate_batch(v_d, prev, dt, clip, rate):  # pragma: no cover - compiled
    for n in range(v_d.shape[0]):
        differentiate(v_d[n], prev[n], dt, clip, rate[n])


@jit
def saturated_batch(e, gains, out):  # pragma: no cover - compiled
    """out (M, 2) = T(e) for velocity errors e (M, 2)."""
    for m in range(e.shape[0]):
        for j in range(2):
            out[m, j] = saturated(e[m, j], j, gains)


@jit
def regressor_batch(v_d, v_d_dot, v, gains, G):  # pragma: no cover - compiled
    """v_d, v_d_dot, v: (N, 3, 2); G: (N, 3, 2, 6)."""
    G[:] = 0.0
    sat = np.empty((3, 2))
    for n in range(v_d.shape[0]):
        saturation(v_d[n], v[n], gains, sat)
        for i in range(3):
            s_u, s_w, g02, g12, g03, g14, g15 = regressor(v_d[n, i], v_d_dot[n, i], v[n, i], sat[i])
            G[n, i, 0, 0], G[n, i, 0, 2], G[n, i, 0, 3] = s_u, g02, g03
            G[n, i, 1, 1], G[n, i, 1, 2], G[n, i, 1, 4], G[n, i, 1, 5] = s_w, g12, g14, g15


@jit
def compensate_batch(kind, theta, bounds, adapt, v_d, v_d_dot, v, dt, gains, v_ref):  # pragma: no cover
    sat = np.empty((3, 2))
    for n in range(v_d.shape[0]):
        saturation(v_d[n], v[n], gains, sat)
        compensate(kind, theta[n], bounds[n], adapt, v_d[n], v_d_dot[n], v[n], sat, dt, v_ref[n])
