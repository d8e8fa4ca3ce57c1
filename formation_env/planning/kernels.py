"""Compiled planning layer: q_des(t), q_des_dot(t) of one formation per call.

The only implementation of the path, heading, shape, table and waypoint formulas of
:mod:`formation_env.planning` (see there for the equations), and the arithmetic of its
:func:`~formation_env.planning.random_plan`: its classes loop these over a batch, and the
environment's step kernel calls them inline (:func:`table_point` for a tabulated
formation, else :func:`path_pose` and :func:`shape_point`). A plan is passed as its arrays:
path offset (N, 2), velocity (N, 2), amplitude, frequency, phase (N, 2, K); shape times
(N, M), shapes (N, M + 1, 3), transition (N,); trajectory tables (U, R, 12) and, per
formation, [its table's slot (-1: analytic), that table's K] (N, 2) (the env step gets
them as ``PlanTable.arrays``). Plans without tabulated formations pass U = 0 (zero-size
tables), so the table branch costs one size check per formation. Imported lazily (numba).
Of the planning package it imports only :mod:`formation_env.planning.constants` (whose
values it compiles in), never the numpy side.
"""

from __future__ import annotations

import math

from formation_env._jit import inline, jit
from formation_env.geometry.kernels import SIN_COS_MAX, sin_cos, wrap
from formation_env.planning.constants import CIRCLE as _CIRCLE
from formation_env.planning.constants import LEMNISCATE as _LEMNISCATE
from formation_env.planning.constants import LINE as _LINE
from formation_env.planning.constants import MIN_PATH_SPEED


@inline
def _sin_cos(arg):  # pragma: no cover - compiled
    """sin, cos of an angle [rad] (a path term's argument, a table's heading): geometry's
    sin_cos (~2.5x cheaper than libm's pair here), libm's beyond its range (a path run
    for ~10^6 s)."""
    if abs(arg) < SIN_COS_MAX:
        return sin_cos(arg)
    return math.sin(arg), math.cos(arg)


@inline
def path_point(offset, velocity, amp, freq, phase, n, t):  # pragma: no cover - compiled
    """Centroid (x, y) [m], (x', y') [m/s], (x'', y'') [m/s^2] of formation n at t [s]:
    c(t) = offset + velocity t + sum_k A_k sin(w_k t + phi_k) per axis.

    A term whose x and y share frequency and phase (a rotated sinusoid: every term of the
    random smooth and lemniscate families) takes one sin and one cos for both axes; the
    others one each per axis. Either way each axis sums the same products in the same
    order (k ascending), so the numbers do not depend on the sharing. Zero amplitudes
    (padding, the paper's x axis) add nothing and are skipped."""
    px, vx, ax = offset[n, 0] + velocity[n, 0] * t, velocity[n, 0], 0.0
    py, vy, ay = offset[n, 1] + velocity[n, 1] * t, velocity[n, 1], 0.0
    for k in range(amp.shape[2]):
        a0, a1 = amp[n, 0, k], amp[n, 1, k]
        f0, f1 = freq[n, 0, k], freq[n, 1, k]
        s = c = 0.0
        if a0 != 0.0:
            s, c = _sin_cos(f0 * t + phase[n, 0, k])
            aw = a0 * f0
            px += a0 * s
            vx += aw * c
            ax -= aw * f0 * s
        if a1 != 0.0:
            if a0 == 0.0 or f0 != f1 or phase[n, 0, k] != phase[n, 1, k]:  # else: the same arg
                s, c = _sin_cos(f1 * t + phase[n, 1, k])
            aw = a1 * f1
            py += a1 * s
            vy += aw * c
            ay -= aw * f1 * s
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
    blend_point(times, shapes, transition, n, t, q, qdot, 3)


@inline
def blend_point(times, values, transition, n, t, out, rate, start):  # pragma: no cover - compiled
    """Any columns scheduled as :func:`shape_point` schedules the shape, for formation n at
    t [s]: out[start + j] = values[n, 0, j] + sum_m w_m(t) (values[n, m + 1, j] -
    values[n, m, j]) and its rate into rate[start + j], j < K, from times (N, M), values
    (N, M + 1, K), transition (N,) [s] (the shape: K = 3, start 3; an R-robot plan's
    followers: K = 2R - 6)."""
    width = transition[n]
    inv_width = 1.0 / width if width > 0.0 else 0.0
    for j in range(values.shape[2]):
        out[start + j] = values[n, 0, j]
        rate[start + j] = 0.0
    for m in range(times.shape[1]):
        weight, r = switch_weight(t - times[n, m], width, inv_width)  # -inf: padding (+inf times)
        for j in range(values.shape[2]):
            delta = values[n, m + 1, j] - values[n, m, j]
            out[start + j] += weight * delta
            rate[start + j] += r * delta


@inline
def switch_weight(since, width, inv_width):  # pragma: no cover - compiled
    """How far a schedule has moved across one switch ``since`` [s] after its time, and the
    rate [1/s]: a right-continuous step (width 0) or the smoothstep of ``width`` [s]
    centred on it (inv_width = 1 / width)."""
    if width > 0.0:
        weight, slope = smoothstep(min(max(since * inv_width + 0.5, 0.0), 1.0))
        return weight, slope * inv_width
    return (1.0 if since >= 0.0 else 0.0), 0.0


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
    sn, cs = _sin_cos(q[n, 2])
    return cs, sn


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
def blend_batch(times, values, transition, t, out, rate):  # pragma: no cover
    """:func:`blend_point` over a batch: out, rate (N, K) at t (N,) [s] (the R-robot plan's
    followers)."""
    for n in range(t.shape[0]):
        blend_point(times, values, transition, n, t[n], out[n], rate[n], 0)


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


# ------------------------------------------------------------------ random plans
# random_plan's family codes _CIRCLE, _LEMNISCATE, _LINE (else: smooth): imported from constants


@jit
def random_plan_rows(u, codes, cst, family, offset, velocity, amp, freq, phase, times,
                     shapes):  # pragma: no cover - compiled
    """The arithmetic of :func:`formation_env.planning.random_plan`, one formation at a time
    (its numpy form made ~60 small array operations, ~240 us for the ~36 plans an env of
    4096 formations redraws per step). Same operations in the same order, so the same
    numbers to the last bit (sums over terms left to right, as numpy's reductions of these
    short rows; the tests compare against a frozen copy of the numpy form).

    u: (n, L) uniforms of the plan draw; codes: (F,) int64, the allowed families' codes
    (_CIRCLE, ...: indices into constants.FAMILIES); cst: [v_lo, v_hi, r_min, box, s_lo,
    s_hi, b_lo, b_hi, g_lo, g_hi, slope, 1 + slope^2, f_lo, f_hi - f_lo, ratio lo,
    ratio hi - lo, lemniscate curvature]. The lanes of u are the _L_* layout of
    formation_env.planning.families (literal here). Writes family (n,) int64
    (index into the allowed families), offset, velocity (n, 2),
    amp, freq, phase (n, 2, 3) (zeros where unused: the caller passes zeroed arrays),
    times (n, M), shapes (n, M + 1, 3).
    """
    n_fam = codes.shape[0]
    v_lo, v_hi, r_min, box = cst[0], cst[1], cst[2], cst[3]
    s_lo, s_hi, b_lo, b_hi, g_lo, g_hi = cst[4], cst[5], cst[6], cst[7], cst[8], cst[9]
    slope, slope_1, f_lo, f_span, q_lo, q_span, curv = cst[10], cst[11], cst[12], cst[13], cst[14], \
        cst[15], cst[16]
    two_pi = 2.0 * math.pi
    m = times.shape[1]
    k_terms = amp.shape[2]
    l_sched = 11 + 3 * k_terms
    for n in range(u.shape[0]):
        f = min(int(u[n, 0] * n_fam), n_fam - 1)
        family[n] = f
        code = codes[f]
        sx, sy = box * (2.0 * u[n, 1] - 1.0), box * (2.0 * u[n, 2] - 1.0)
        rot = 0.0 + (two_pi - 0.0) * u[n, 3]
        cos_r, sin_r = math.cos(rot), math.sin(rot)
        speed = v_lo + (v_hi - v_lo) * u[n, 4]
        phase0 = 0.0 + (two_pi - 0.0) * u[n, 6]
        if code == _CIRCLE:
            radius = r_min + (3.0 * r_min - r_min) * u[n, 7]
            w = (1.0 if u[n, 5] < 0.5 else -1.0) * speed / radius
            amp[n, 0, 0], amp[n, 1, 0] = radius, radius
            freq[n, 0, 0], freq[n, 1, 0] = w, w
            phase[n, 0, 0], phase[n, 1, 0] = phase0 + math.pi / 2.0, phase0
        elif code == _LEMNISCATE:
            ratio = q_lo + q_span * u[n, 8]
            a_l = (1.0 + (1.5 - 1.0) * u[n, 9]) * curv * r_min
            b_l = ratio * a_l
            w = speed / math.hypot(a_l, 2.0 * b_l)
            amp[n, 0, 0], amp[n, 1, 0] = a_l * cos_r, a_l * sin_r
            amp[n, 0, 1], amp[n, 1, 1] = -b_l * sin_r, b_l * cos_r
            freq[n, 0, 0], freq[n, 1, 0] = w, w
            freq[n, 0, 1], freq[n, 1, 1] = 2.0 * w, 2.0 * w
            phase[n, 0, 0], phase[n, 1, 0] = phase0, phase0
            phase[n, 0, 1], phase[n, 1, 1] = 2.0 * phase0, 2.0 * phase0
        elif code == _LINE:
            velocity[n, 0], velocity[n, 1] = speed * cos_r, speed * sin_r
        else:  # smooth
            drift = speed / math.sqrt(slope_1)
            s1, s2 = 0.0, 0.0  # numpy's row sums: left to right
            for k in range(k_terms):
                w = f_lo + f_span * u[n, 11 + k]
                wt = 0.1 + 0.9 * u[n, 11 + k_terms + k]
                if k == 0:
                    s1, s2 = wt * w, wt * (w * w)
                else:
                    s1 += wt * w
                    s2 += wt * (w * w)
            scale = (0.25 + (1.0 - 0.25) * u[n, 10]) * min(slope * drift / s1, drift * drift / r_min / s2)
            velocity[n, 0], velocity[n, 1] = drift * cos_r, drift * sin_r
            for k in range(k_terms):
                w = f_lo + f_span * u[n, 11 + k]
                a_s = scale * (0.1 + 0.9 * u[n, 11 + k_terms + k])
                ph = two_pi * u[n, 11 + 2 * k_terms + k]
                amp[n, 0, k], amp[n, 1, k] = -a_s * sin_r, a_s * cos_r
                freq[n, 0, k], freq[n, 1, k] = w, w
                phase[n, 0, k], phase[n, 1, k] = ph, ph
        for i in range(2):  # the centroid starts at (sx, sy)
            total = amp[n, i, 0] * math.sin(phase[n, i, 0])
            for k in range(1, k_terms):
                total += amp[n, i, k] * math.sin(phase[n, i, k])
            offset[n, i] = (sx if i == 0 else sy) - total
        elapsed = 0.0
        for j in range(m):
            gap = g_lo + (g_hi - g_lo) * u[n, l_sched + j]
            elapsed = gap if j == 0 else elapsed + gap
            times[n, j] = elapsed
        for j in range(m + 1):
            base = l_sched + m + 3 * j
            shapes[n, j, 0] = s_lo + (s_hi - s_lo) * u[n, base]
            shapes[n, j, 1] = s_lo + (s_hi - s_lo) * u[n, base + 1]
            shapes[n, j, 2] = b_lo + (b_hi - b_lo) * u[n, base + 2]
