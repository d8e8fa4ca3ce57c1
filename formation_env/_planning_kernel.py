"""Compiled planning layer: q_des(t), q_des_dot(t) of one formation per call.

The only implementation of the path, heading and shape formulas of
:mod:`formation_env.planning` (see there for the equations): its classes loop these over a
batch, and the environment's step kernel calls them inline. A plan is passed as its arrays:
path offset (N, 2), velocity (N, 2), amplitude, frequency, phase (N, 2, K); shape times
(N, M), shapes (N, M + 1, 3), transition (N,). Imported lazily (numba).
"""

from __future__ import annotations

import math

from formation_env._geometry_kernel import wrap
from formation_env._jit import inline, jit
from formation_env.planning import MIN_PATH_SPEED


@inline
def _axis(offset, velocity, amp, freq, phase, n, i, t):  # pragma: no cover - compiled
    """Position, velocity, acceleration of axis i (0: x, 1: y) of formation n's centroid."""
    pos, vel, acc = offset[n, i] + velocity[n, i] * t, velocity[n, i], 0.0
    for k in range(amp.shape[2]):
        if amp[n, i, k] == 0.0:  # padding (and the paper's x axis): nothing to add
            continue
        arg = freq[n, i, k] * t + phase[n, i, k]
        aw = amp[n, i, k] * freq[n, i, k]
        s = math.sin(arg)
        pos += amp[n, i, k] * s
        vel += aw * math.cos(arg)
        acc -= aw * freq[n, i, k] * s
    return pos, vel, acc


@inline
def path_point(offset, velocity, amp, freq, phase, n, t):  # pragma: no cover - compiled
    """Centroid (x, y) [m], (x', y') [m/s], (x'', y'') [m/s^2] of formation n at t [s]:
    c(t) = offset + velocity t + sum_k A_k sin(w_k t + phi_k) per axis."""
    px, vx, ax = _axis(offset, velocity, amp, freq, phase, n, 0, t)
    py, vy, ay = _axis(offset, velocity, amp, freq, phase, n, 1, t)
    return px, py, vx, vy, ax, ay


@inline
def path_pose(offset, velocity, amp, freq, phase, n, t, q, qdot):  # pragma: no cover
    """P_Fd = [xFd, yFd, psiFd] into q[0:3] and its rate into qdot[0:3]; psiFd =
    atan2(x', y') (= pi/2 - atan2(y', x'), wrapped), psiFd_dot = -(x' y'' - y' x'') /
    |c'|^2. Returns (ok, cos psiFd, sin psiFd) = (|c'| >= MIN_PATH_SPEED, y' / |c'|,
    x' / |c'|) (where not ok: the heading rate is 0 and (cos, sin) = (1, 0))."""
    px, py, vx, vy, ax, ay = path_point(offset, velocity, amp, freq, phase, n, t)
    speed2 = vx * vx + vy * vy
    q[0], q[1], q[2] = px, py, wrap(math.atan2(vx, vy))
    qdot[0], qdot[1] = vx, vy
    if speed2 < MIN_PATH_SPEED * MIN_PATH_SPEED:
        qdot[2] = 0.0
        return False, 1.0, 0.0
    inv_speed = 1.0 / math.sqrt(speed2)
    qdot[2] = (vy * ax - vx * ay) * (inv_speed * inv_speed)
    return True, vy * inv_speed, vx * inv_speed


@inline
def shape_point(times, shapes, transition, n, t, q, qdot):  # pragma: no cover - compiled
    """S_Fd = [pFd, qFd, betaFd] into q[3:6] and its rate into qdot[3:6]: steps at the
    switch times (right-continuous, rate 0) or, with transition T > 0, quintic smoothsteps
    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = (t - t_j) / T + 1/2 clipped to [0, 1]."""
    width = transition[n]
    inv_width = 1.0 / width if width > 0.0 else 0.0
    for j in range(3):
        q[3 + j] = shapes[n, 0, j]
        qdot[3 + j] = 0.0
    for m in range(times.shape[1]):
        since = t - times[n, m]  # -inf for padding (+inf switch times)
        if width > 0.0:
            tau = min(max(since * inv_width + 0.5, 0.0), 1.0)
            tau2 = tau * tau
            weight = tau2 * tau * (10.0 - 15.0 * tau + 6.0 * tau2)
            rate = 30.0 * tau2 * (1.0 - tau) ** 2 * inv_width
        else:
            weight, rate = (1.0 if since >= 0.0 else 0.0), 0.0
        for j in range(3):
            delta = shapes[n, m + 1, j] - shapes[n, m, j]
            q[3 + j] += weight * delta
            qdot[3 + j] += rate * delta


# ------------------------------------------------------------------ batch loops (numpy API)
@jit
def path_batch(offset, velocity, amp, freq, phase, t, pos, vel, acc):  # pragma: no cover
    for n in range(t.shape[0]):
        r = path_point(offset, velocity, amp, freq, phase, n, t[n])
        pos[n, 0], pos[n, 1], vel[n, 0], vel[n, 1], acc[n, 0], acc[n, 1] = r


@jit
def pose_batch(offset, velocity, amp, freq, phase, t, q, qdot):  # pragma: no cover
    """Returns the first formation whose path speed vanishes at its t, or -1."""
    bad = -1
    for n in range(t.shape[0]):
        if not path_pose(offset, velocity, amp, freq, phase, n, t[n], q[n], qdot[n])[0] and bad < 0:
            bad = n
    return bad


@jit
def shape_batch(times, shapes, transition, t, q, qdot):  # pragma: no cover
    for n in range(t.shape[0]):
        shape_point(times, shapes, transition, n, t[n], q[n], qdot[n])
