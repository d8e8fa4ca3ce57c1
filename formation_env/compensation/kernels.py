"""Compiled dynamic compensation layer (eqs. 9-10), one formation per call.

These scalar functions are the only implementation: the compensators of
:mod:`formation_env.compensation.compensators` loop them over a batch (their docstrings give
the equations and the reasons), and the environment's step kernel
(:mod:`formation_env.envs.kernels`) calls them inline for the residual action layer. Row
arguments are per-formation views, (robots, ...). Imported lazily (numba).
"""

from __future__ import annotations

import math

import numpy as np

from formation_env._jit import inline, jit

#: compensator kinds the compiled step runs (the ``kernel_kind`` of the registry's entries)
NONE, FIXED, ADAPTIVE = 0, 1, 2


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
    """T(v_d - v) of eq. 9 for the R robots of a formation into sat (R, 2) (or for any rows
    (M, 2): the env step passes every robot of its formations in one call):
    [l_u tanh(k_u / l_u u_err), l_w tanh(k_w / l_w w_err)], gains = [k_u, k_w, l_u, l_w]
    (:func:`saturated`'s numbers: the same quotients k / l, taken once per formation, not
    per robot: the compiler cannot hoist them past the stores into sat)."""
    l_u, l_w = gains[2], gains[3]
    r_u, r_w = gains[0] / l_u, gains[1] / l_w
    for i in range(v_d.shape[0]):
        sat[i, 0] = l_u * _tanh(r_u * (v_d[i, 0] - v[i, 0]))
        sat[i, 1] = l_w * _tanh(r_w * (v_d[i, 1] - v[i, 1]))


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
def leak_factors(adapt, dt):  # pragma: no cover - compiled
    """The implicit leakage factors 1 / (1 + Ts gamma Gamma) of eq. 10's update, one per
    parameter (adapt = [gamma (6), gamma Gamma (6)], dt = Ts [s]): constants of a run,
    taken once per batch, not per formation."""
    return (1.0 / (1.0 + dt * adapt[6]), 1.0 / (1.0 + dt * adapt[7]), 1.0 / (1.0 + dt * adapt[8]),
            1.0 / (1.0 + dt * adapt[9]), 1.0 / (1.0 + dt * adapt[10]), 1.0 / (1.0 + dt * adapt[11]))


@inline
def compensate(kind, theta, bounds, adapt, v_d, v_d_dot, v, sat, dt, v_ref, decay):  # pragma: no cover
    """The compensation layer of one formation into v_ref (R, 2): v_d ("none"), eq. 9 with
    theta^ (R, 6) ("fixed"), or eq. 9 then the normalised, projected update of eq. 10
    ("adaptive", see AdaptiveCompensation; the command uses the estimates before the
    update). adapt = [gamma (6), leak = gamma Gamma (6)]; decay = :func:`leak_factors` of
    adapt and dt; bounds (2, R, 6): the projection box (floors included); sat (R, 2):
    :func:`saturation` of this formation. G's zeros are skipped, not multiplied; the
    update's divisions are reciprocals taken once."""
    for i in range(v_d.shape[0]):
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
def saturated_batch(e, gains, out):  # pragma: no cover - compiled
    """out (M, 2) = T(e) for velocity errors e (M, 2)."""
    for m in range(e.shape[0]):
        for j in range(2):
            out[m, j] = saturated(e[m, j], j, gains)


@jit
def regressor_batch(v_d, v_d_dot, v, gains, G):  # pragma: no cover - compiled
    """v_d, v_d_dot, v: (N, R, 2); G: (N, R, 2, 6)."""
    G[:] = 0.0
    sat = np.empty(v_d.shape[1:])
    for n in range(v_d.shape[0]):
        saturation(v_d[n], v[n], gains, sat)
        for i in range(v_d.shape[1]):
            s_u, s_w, g02, g12, g03, g14, g15 = regressor(v_d[n, i], v_d_dot[n, i], v[n, i], sat[i])
            G[n, i, 0, 0], G[n, i, 0, 2], G[n, i, 0, 3] = s_u, g02, g03
            G[n, i, 1, 1], G[n, i, 1, 2], G[n, i, 1, 4], G[n, i, 1, 5] = s_w, g12, g14, g15


@jit
def compensate_batch(kind, theta, bounds, adapt, v_d, v_d_dot, v, dt, gains, v_ref):  # pragma: no cover
    sat = np.empty(v_d.shape[1:])
    decay = leak_factors(adapt, dt)
    for n in range(v_d.shape[0]):
        saturation(v_d[n], v[n], gains, sat)
        compensate(kind, theta[n], bounds[n], adapt, v_d[n], v_d_dot[n], v[n], sat, dt, v_ref[n], decay)
