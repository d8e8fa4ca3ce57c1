"""Compiled control layer, one formation per call: the formation error, eq. 6, the
conversion to robot velocities (J^-1 and eq. 2) and the v_d differentiation.

These scalar functions are the only implementation: :mod:`formation_env.control.law` and
:mod:`formation_env.control.multilayer` loop them over a batch (their docstrings give the
equations and the reasons), and the environment's step kernel
(:mod:`formation_env.envs.kernels`) calls them inline. Row arguments are per-formation
views; the robot count is the rows' first dimension. Imported lazily (numba).
"""

from __future__ import annotations

import math

import numpy as np

from formation_env._jit import inline, jit
from formation_env.geometry.kernels import follower_rate, inverse_jacobian_apply_cs, wrap


@inline
def formation_error(q_des, q, err):  # pragma: no cover - compiled
    """err = q_des - q (2R,) with the heading difference wrapped to [-pi, pi) (the
    followers' d_k of R > 3 robots are lengths: plain differences)."""
    for j in range(6):  # (a constant bound: the triangle's loop unrolled, as before R robots)
        err[j] = q_des[j] - q[j]
    err[2] = wrap(err[2])
    for j in range(6, q.shape[0]):
        err[j] = q_des[j] - q[j]


@inline
def control_law(q_err, q_des_dot, kappa, sat, q_dot_ref):  # pragma: no cover - compiled
    """Eq. 6: q_dot_ref = q_des_dot + clip(kappa q_err, -sat, sat) (sat = inf: no
    saturation); q_err from :func:`formation_error`; kappa, sat (2R,): one per entry."""
    for j in range(6):  # (the triangle's, unrolled; then the followers')
        q_dot_ref[j] = q_des_dot[j] + min(max(kappa[j] * q_err[j], -sat[j]), sat[j])
    for j in range(6, q_err.shape[0]):
        q_dot_ref[j] = q_des_dot[j] + min(max(kappa[j] * q_err[j], -sat[j]), sat[j])


@inline
def robot_velocities(q, q_trig, q_dot_ref, cpsi, spsi, a, v_d):  # pragma: no cover - compiled
    """x_dot = J^-1(q) q_dot_ref, then eq. 2 per robot i: u_d = cos psi x' + sin psi y',
    w_d = (-sin psi x' + cos psi y') / a_i, into v_d (3, 2); q_trig: cos, sin of betaF and
    of psiF; cpsi, spsi (3,): cos and sin of the robots' headings. The paper's triangle
    (R = 3); R > 3: :func:`cluster_velocities`."""
    cb, sb, c, s = q_trig
    point_velocities(inverse_jacobian_apply_cs(q, q_dot_ref, cb, sb, c, s), cpsi, spsi, a, v_d)


@inline
def cluster_velocities(q, q_trig, q_dot_ref, cpsi, spsi, a, v_d, xd):  # pragma: no cover - compiled
    """:func:`robot_velocities` for R > 3 robots (q, q_dot_ref (2R,), v_d (R, 2)): J^-1's
    triangle rows (eqs. 3-5) and the followers' rows
    (:func:`formation_env.geometry.kernels.follower_rate`) into xd (2R,), then eq. 2. (Kept
    apart from robot_velocities: the env's R = 3 step keeps that function's code, measured
    ~0.1 ms per step faster at N = 4096 than one function with both.)"""
    cb, sb, c, s = q_trig
    x3 = inverse_jacobian_apply_cs(q, q_dot_ref, cb, sb, c, s)
    for j in range(6):
        xd[j] = x3[j]
    for k in range(3, v_d.shape[0]):
        xd[2 * k], xd[2 * k + 1] = follower_rate(c, s, q[2 * k], q[2 * k + 1], q_dot_ref[0], q_dot_ref[1],
                                                 q_dot_ref[2], q_dot_ref[2 * k], q_dot_ref[2 * k + 1])
    point_velocities(xd, cpsi, spsi, a, v_d)


@inline
def point_velocities(xd, cpsi, spsi, a, v_d):  # pragma: no cover - compiled
    """Eq. 2 (K_r^-1) per robot i: the point-of-interest velocity (xd[2 i], xd[2 i + 1])
    [m/s] to u_d = cos psi x' + sin psi y', w_d = (-sin psi x' + cos psi y') / a_i, into
    v_d (R, 2); cpsi, spsi (R,): cos, sin of the robots' headings."""
    for i in range(v_d.shape[0]):
        c, s = cpsi[i], spsi[i]
        v_d[i, 0] = c * xd[2 * i] + s * xd[2 * i + 1]
        v_d[i, 1] = (-s * xd[2 * i] + c * xd[2 * i + 1]) / a[i]


@inline
def differentiate(v_d, prev, dt, clip, rate):  # pragma: no cover - compiled
    """Backward difference (v_d - prev) / dt clipped to +-clip, 0 where prev is NaN (first
    step after a reset); then prev = v_d. All (R, 2)."""
    rate_dt = 1.0 / dt
    for i in range(v_d.shape[0]):
        for j in range(2):
            r = (v_d[i, j] - prev[i, j]) * rate_dt
            rate[i, j] = 0.0 if math.isnan(r) else min(max(r, -clip[j]), clip[j])
            prev[i, j] = v_d[i, j]


# ------------------------------------------------------------------ batch loops (numpy API)
@jit
def error_batch(q_des, q, out):  # pragma: no cover - compiled
    for n in range(q.shape[0]):
        formation_error(q_des[n], q[n], out[n])


@jit
def control_batch(q, q_des, q_des_dot, kappa, sat, out):  # pragma: no cover - compiled
    err = np.empty(q.shape[1])
    for n in range(q.shape[0]):
        formation_error(q_des[n], q[n], err)
        control_law(err, q_des_dot[n], kappa, sat, out[n])


@jit
def velocities_batch(q, q_dot_ref, psi, a, out):  # pragma: no cover - compiled
    for n in range(q.shape[0]):
        trig = math.cos(q[n, 5]), math.sin(q[n, 5]), math.cos(q[n, 2]), math.sin(q[n, 2])
        robot_velocities(q[n], trig, q_dot_ref[n], np.cos(psi[n]), np.sin(psi[n]), a[n], out[n])


@jit
def point_velocities_batch(xd, psi, a, out):  # pragma: no cover - compiled
    """out (N, R, 2) = eq. 2 of xd (N, 2R) at headings psi (N, R) [rad], offsets a (N, R)."""
    for n in range(xd.shape[0]):
        point_velocities(xd[n], np.cos(psi[n]), np.sin(psi[n]), a[n], out[n])


@jit
def differentiate_batch(v_d, prev, dt, clip, rate):  # pragma: no cover - compiled
    for n in range(v_d.shape[0]):
        differentiate(v_d[n], prev[n], dt, clip, rate[n])
