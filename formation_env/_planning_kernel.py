"""Compiled planning layer: q_des(t), q_des_dot(t) of one formation per call.

The only implementation of the path, heading, shape, table and waypoint formulas of
:mod:`formation_env.planning` (see there for the equations): its classes loop these over a
batch, and the environment's step kernel calls them inline (:func:`table_point` for a
tabulated formation, else :func:`path_pose` and :func:`shape_point`). A plan is passed as
its arrays: path offset (N, 2), velocity (N, 2), amplitude, frequency, phase (N, 2, K);
shape times (N, M), shapes (N, M + 1, 3), transition (N,); trajectory tables (U, R, 12)
and, per formation, [its table's slot (-1: analytic), that table's K] (N, 2) (the env
step gets them as ``PlanTable.arrays``). Plans without tabulated formations pass U = 0
(zero-size tables), so the table branch costs one size check per formation. Imported
lazily (numba).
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
    return _heading(px, py, vx, vy, ax, ay, q, qdot)


@inline
def _heading(px, py, vx, vy, ax, ay, q, qdot):  # pragma: no cover - compiled
    """[x, y, psiFd] into q[0:3], rates into qdot[0:3] from the centroid's position,
    velocity and acceleration (Section V's heading along the path velocity); returns
    (ok, cos psiFd, sin psiFd) as :func:`path_pose` says."""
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
def smoothstep(tau):  # pragma: no cover - compiled
    """The C2 quintic s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and ds/dtau = 30 tau^2 (1 - tau)^2,
    for tau in [0, 1] (s(0) = 0, s(1) = 1, first and second derivatives 0 at both ends)."""
    tau2 = tau * tau
    return tau2 * tau * (10.0 - 15.0 * tau + 6.0 * tau2), 30.0 * tau2 * (1.0 - tau) ** 2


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
            weight, slope = smoothstep(min(max(since * inv_width + 0.5, 0.0), 1.0))
            rate = slope * inv_width
        else:
            weight, rate = (1.0 if since >= 0.0 else 0.0), 0.0
        for j in range(3):
            delta = shapes[n, m + 1, j] - shapes[n, m, j]
            q[3 + j] += weight * delta
            qdot[3 + j] += rate * delta


@inline
def table_point(table, j, last, u, q, qdot, n):  # pragma: no cover - compiled
    """q_des into q[n, 0:6] and q_des_dot into qdot[n, 0:6] from trajectory table j at the
    grid coordinate u = t / dt (float). Row i holds [q_des, q_des_dot] at t_i = i dt,
    i = 0..K, K = ``last``. An integral u in [0, K] reads row u exactly (the env step
    passes its step count); between rows, both halves are interpolated linearly (the
    heading along the wrapped difference, so a table crossing +-pi interpolates the short
    way); before t = 0 the first row and after t_K the last row hold, with zero rate.
    Returns (cos psiF, sin psiF) of the written heading. (q, qdot are (N, 6) and n the row,
    and the env step branches between this and the analytic pair itself: an inline helper
    holding both branches, fed the plan's arrays and row views, kept numba from pruning
    their reference counting, +0.17 us per formation and step for every plan, measured.)"""
    if u >= last or u <= 0.0:
        i = last if u >= last else 0
        still = u != i  # outside the grid: the trajectory holds still
        for c in range(6):
            q[n, c] = table[j, i, c]
            qdot[n, c] = 0.0 if still else table[j, i, 6 + c]
    else:
        i = int(u)  # floor: u > 0
        f = u - i
        if f == 0.0:  # a grid time: the row itself, bit for bit
            for c in range(6):
                q[n, c] = table[j, i, c]
                qdot[n, c] = table[j, i, 6 + c]
        else:
            for c in range(6):
                lo, hi = table[j, i, c], table[j, i + 1, c]
                q[n, c] = lo + f * (wrap(hi - lo) if c == 2 else hi - lo)
                lo, hi = table[j, i, 6 + c], table[j, i + 1, 6 + c]
                qdot[n, c] = lo + f * (hi - lo)
    return math.cos(q[n, 2]), math.sin(q[n, 2])


@inline
def _hermite(p0, m0, p1, m1, h, s):  # pragma: no cover - compiled
    """Cubic Hermite segment from p0 (slope m0) to p1 (slope m1) over a time h, at s in
    [0, 1]: p = h00 p0 + h10 h m0 + h01 p1 + h11 h m1 with h00 = 2s^3 - 3s^2 + 1,
    h10 = s^3 - 2s^2 + s, h01 = 3s^2 - 2s^3, h11 = s^3 - s^2; returns p, dp/dt, d2p/dt2."""
    s2 = s * s
    s3 = s2 * s
    m0, m1 = m0 * h, m1 * h
    pos = (2.0 * s3 - 3.0 * s2 + 1.0) * p0 + (s3 - 2.0 * s2 + s) * m0 + (3.0 * s2 - 2.0 * s3) * p1 \
        + (s3 - s2) * m1
    vel = (6.0 * s2 - 6.0 * s) * (p0 - p1) + (3.0 * s2 - 4.0 * s + 1.0) * m0 + (3.0 * s2 - 2.0 * s) * m1
    acc = (12.0 * s - 6.0) * (p0 - p1) + (6.0 * s - 4.0) * m0 + (6.0 * s - 2.0) * m1
    return pos, vel / h, acc / (h * h)


@inline
def waypoint_point(times, points, tangents, shape_times, shape_values, t, q, qdot):  # pragma: no cover
    """q_des, q_des_dot of a waypoint trajectory at t [s] into q, qdot (6,).

    Centroid: the cubic Hermite spline through (times[k], points[k]) with velocities
    tangents[k] (C1; outside [times[0], times[-1]] a straight line at the end velocity);
    heading along its velocity as :func:`path_pose`. Shape: shape_values[j] at
    shape_times[j], a :func:`smoothstep` from one to the next in between (C2, zero rate at
    every keyframe), the end values held outside. Returns ok (the path speed is >=
    MIN_PATH_SPEED, else the heading is undefined)."""
    last = times.shape[0] - 1
    if t <= times[0] or t >= times[last]:
        k = 0 if t <= times[0] else last
        dt = t - times[k]
        px = points[k, 0] + tangents[k, 0] * dt
        py = points[k, 1] + tangents[k, 1] * dt
        vx, vy, ax, ay = tangents[k, 0], tangents[k, 1], 0.0, 0.0
    else:
        k = 0  # the interval [times[k], times[k + 1]) holding t: binary search
        hi = last
        while hi - k > 1:
            mid = (k + hi) // 2
            if times[mid] <= t:
                k = mid
            else:
                hi = mid
        h = times[k + 1] - times[k]
        s = (t - times[k]) / h
        px, vx, ax = _hermite(points[k, 0], tangents[k, 0], points[k + 1, 0], tangents[k + 1, 0], h, s)
        py, vy, ay = _hermite(points[k, 1], tangents[k, 1], points[k + 1, 1], tangents[k + 1, 1], h, s)
    ok, _, _ = _heading(px, py, vx, vy, ax, ay, q, qdot)
    m = shape_times.shape[0] - 1
    for c in range(3):
        q[3 + c], qdot[3 + c] = shape_values[0 if t <= shape_times[0] else m, c], 0.0
    if shape_times[0] < t < shape_times[m]:
        j = 0
        while shape_times[j + 1] <= t:
            j += 1
        width = shape_times[j + 1] - shape_times[j]
        weight, slope = smoothstep((t - shape_times[j]) / width)
        for c in range(3):
            delta = shape_values[j + 1, c] - shape_values[j, c]
            q[3 + c] = shape_values[j, c] + weight * delta
            qdot[3 + c] = slope / width * delta
    return ok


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


@jit
def table_batch(table, index, u, q, qdot):  # pragma: no cover
    """:func:`table_point` for the formations n with a table, index[n] = [slot >= 0, K]
    (the others untouched)."""
    for n in range(u.shape[0]):
        if index[n, 0] >= 0:
            table_point(table, index[n, 0], index[n, 1], u[n], q, qdot, n)


@jit
def waypoint_batch(times, points, tangents, shape_times, shape_values, t, q, qdot):  # pragma: no cover
    """:func:`waypoint_point` at each t[n]; returns the first n whose path speed vanishes, or -1."""
    bad = -1
    for n in range(t.shape[0]):
        if not waypoint_point(times, points, tangents, shape_times, shape_values, t[n], q[n], qdot[n]) \
                and bad < 0:
            bad = n
    return bad
