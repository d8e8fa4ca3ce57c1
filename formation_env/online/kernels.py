"""The on-line planning layer's compiled parts: sampling the off-line plan ahead, the
reactive planner's choice of a lateral offset and a shape blend, their rate limits, and
the references it hands the control layer (one formation per call; the env step runs
them inline between its ``_plan`` and ``_control`` stages). Imported lazily (numba).

The planner only changes references, never actuator commands (the paper's On-line
Planning Layer "changes the references in order to make the formation react to the
environment"). What it changes, per formation and step, is a lateral offset o [m] of the
desired centroid (left of the path positive) and a blend l in [0, 1] from the plan's shape
to a column: q_des' = q_des + o * left(psiFd) (position), S' = (1 - l) S + l S_column
(shape), psiFd unchanged (the formation keeps facing along the path), with the exact rates
q_des_dot' = q_des_dot + o_dot left + o d(left)/dt and S_dot' = (1 - l) S_dot + l_dot
(S_column - S) (eq. 6 uses q_des_dot as its feed-forward).
"""

from __future__ import annotations

import math

from formation_env._jit import inline
from formation_env.geometry.kernels import follower_point, inverse_cs
from formation_env.obstacles.kernels import nearest_obstacle
from formation_env.online.constants import BLENDS
from formation_env.planning.kernels import blend_point, path_pose, shape_point, table_point


@inline
def plan_sample(offset, velocity, amp, freq, phase, times, shapes, transition, table, index, n, t, dt, q,
                qdot, row, row_dot):  # pragma: no cover - compiled
    """The off-line plan of formation n at time t [s] into q, qdot (6,) (its table, read at
    the grid coordinate t / dt, or its path and shape schedule; row, row_dot (1, 6)
    scratch); returns (cos psiFd, sin psiFd)."""
    if table.shape[0] != 0 and index[n, 0] >= 0:
        c, s = table_point(table, index[n, 0], index[n, 1], t / dt, row, row_dot, 0)
        for j in range(6):
            q[j], qdot[j] = row[0, j], row_dot[0, j]
        return c, s
    _, c, s = path_pose(offset, velocity, amp, freq, phase, n, t, q, qdot)
    shape_point(times, shapes, transition, n, t, q, qdot)
    return c, s


@inline
def clearance_of(px, py, circles, segments, radius):  # pragma: no cover - compiled
    """Distance [m] from a robot's footprint (a disc of ``radius`` at (px, py)) to the
    nearest obstacle (negative: overlapping; inf: no obstacle)."""
    return nearest_obstacle(px, py, circles, segments)[0] - radius


@inline
def choose(fail, worst, offsets, o_now, w_blend, w_offset, w_change):  # pragma: no cover - compiled
    """(offset index, blend index) of the candidate to steer to: among those feasible for
    the longest horizon (largest ``fail``: the first sample ahead where one comes closer
    than the margin, samples + 1 if none), the cheapest by w_blend l + w_offset |o| +
    w_change |o - o_now|; if every one fails at the first sample, the one whose worst
    clearance (``worst``) is largest."""
    best_fail = 0
    for k in range(fail.shape[0]):
        for m in range(BLENDS):
            best_fail = max(best_fail, fail[k, m])
    bk, bm, best = 0, 0, math.inf
    for k in range(fail.shape[0]):
        for m in range(BLENDS):
            if best_fail > 1:
                if fail[k, m] != best_fail:
                    continue
                cost = (w_blend * m / (BLENDS - 1) + w_offset * abs(offsets[k])
                        + w_change * abs(offsets[k] - o_now))
            else:
                cost = -worst[k, m]
            if cost < best:
                bk, bm, best = k, m, cost
    return bk, bm


@inline
def second_order(value, rate, target, omega, rate_max, acc_max, dt, lo, hi):  # pragma: no cover - compiled
    """(new value, new rate): a critically damped second-order filter towards target,
    acceleration omega^2 (target - value) - 2 omega rate clipped to +-acc_max, rate to
    +-rate_max, value to [lo, hi] (semi-implicit Euler: value += new rate * dt, so the
    rate is the value's own (new - old) / dt). A reference changed this way has bounded
    first and second derivatives: eq. 6 feeds q_des_dot forward, and the compensation
    layer differentiates v_d (a jump in q_des_dot is a spike of v_d_dot that saturates the
    robots and drove the adaptive estimates of eq. 10 off, measured)."""
    acc = min(max(omega * omega * (target - value) - 2.0 * omega * rate, -acc_max), acc_max)
    new_rate = min(max(rate + acc * dt, -rate_max), rate_max)
    new = min(max(value + new_rate * dt, lo), hi)
    return new, (new - value) / dt


@inline
def reactive_plan(n, t, dt, plan, circles, segments, p, column, state, q, qdot, work):  # pragma: no cover
    """The reactive planner for formation n at time t [s]: rewrites q, qdot (6,) (the
    off-line plan at t, already evaluated) into the references the control layer tracks,
    and advances state (4,) [o, l, o_dot, l_dot].

    The rule (a local search over lateral offsets of the reference path, as the
    Frenet-frame planners of Werling et al., ICRA 2010, choose among lateral offsets; the
    formation narrowed as the "formation scaling" schemes do to pass a doorway, e.g.
    Alonso-Mora et al., 2015): a candidate is a target (offset o_k in [-offset_max,
    offset_max] every offset_step, blend l_m = m / (BLENDS - 1)); its references are
    predicted by running :func:`second_order` from the current state towards it, and
    checked at the plan's samples t + j * sample_period, j = 1..samples_ahead (the robots'
    desired positions, with the plan's own heading and shape at that time, and the
    predicted o, l: the way there is checked, not only the target). A candidate fails a
    sample where a robot's footprint comes within ``margin`` of an obstacle.
    :func:`choose` picks one. Samples farther than every candidate's reach from the
    nearest obstacle pass without the per-candidate checks (most of an episode: one
    distance query per sample).

    Args:
        plan: the Plans record's arrays (offset, velocity, terms, times, shapes,
            transition, tables, index).
        circles, segments: formation n's obstacles (views of its valid rows).
        p: (offset_max, offset_step, sample_period, samples_ahead, margin, radius, omega,
            offset_rate, offset_acc, blend_rate, blend_acc, w_blend, w_offset, w_change).
        column: (2R - 3,) the column shape [pF, qF, betaF, d_4, ..., d_R]
            (:func:`formation_env.online.planners.column_shape`).
        work: (fail (K, BLENDS) int64, worst (K, BLENDS), offsets (K,), o_pred (K, J + 1),
            l_pred (BLENDS, J + 1), sq, sqd (6,), row, row_dot (1, 6), fx (R - 3, 2), hf,
            hfd (2R - 6,)) scratch, K offsets, J = samples_ahead.

    R > 3: the followers' places are checked too, their d_k (the plan's at the sample time,
    ``plan[8]`` on the triangle's schedule) blended towards the column's with the
    triangle's shape.
    """
    (offset_max, offset_step, period, ahead, margin, radius, omega, offset_rate, offset_acc, blend_rate,
     blend_acc, w_blend, w_offset, w_change) = p
    fail, worst, offsets, o_pred, l_pred, sq, sqd, row, row_dot, fx, hf, hfd = work
    followers = plan[8]  # (N, M + 1, 2R - 6) the followers' d_k at each shape
    nf = followers.shape[2] // 2
    num = offsets.shape[0]
    per = max(int(round(period / dt)), 1)  # filter steps per sample
    for k in range(num):
        offsets[k] = (k - (num - 1) // 2) * offset_step  # an exact 0 in the middle (the plan)
        o, r = state[0], state[2]
        o_pred[k, 0] = o
        for j in range(1, ahead + 1):
            for _ in range(per):
                o, r = second_order(o, r, offsets[k], omega, offset_rate, offset_acc, dt, -offset_max,
                                    offset_max)
            o_pred[k, j] = o
        for m in range(BLENDS):
            fail[k, m] = ahead + 1
            worst[k, m] = math.inf
    for m in range(BLENDS):
        lam, r = state[1], state[3]
        l_pred[m, 0] = lam
        for j in range(1, ahead + 1):
            for _ in range(per):
                lam, r = second_order(lam, r, m / (BLENDS - 1), omega, blend_rate, blend_acc, dt, 0.0, 1.0)
            l_pred[m, j] = lam
    reach = max(column[0], column[1])
    for f in range(nf):  # a follower as far from the centroid as its d_k, planned or in the column
        reach = max(reach, math.hypot(column[3 + 2 * f], column[4 + 2 * f]))
        for m in range(followers.shape[1]):
            reach = max(reach, math.hypot(followers[n, m, 2 * f], followers[n, m, 2 * f + 1]))
    for j in range(1, ahead + 1):
        c, s = plan_sample(plan[0], plan[1], plan[2][0], plan[2][1], plan[2][2], plan[3], plan[4], plan[5],
                           plan[6], plan[7], n, t + j * per * dt, dt, sq, sqd, row, row_dot)
        lx, ly = -c, s  # left of the path direction (sin psi, cos psi)
        if nf != 0:  # the followers' planned d_k at the sample
            blend_point(plan[3], followers, plan[5], n, t + j * per * dt, hf, hfd, 0)
        d0 = nearest_obstacle(sq[0], sq[1], circles, segments)[0]
        if d0 > offset_max + max(reach, sq[3], sq[4]) + radius + margin:
            continue  # nothing any candidate could touch at this sample
        for m in range(BLENDS):
            lam = l_pred[m, j]
            x = inverse_cs(sq[0], sq[1], c, s, (1.0 - lam) * sq[3] + lam * column[0],
                           (1.0 - lam) * sq[4] + lam * column[1], (1.0 - lam) * sq[5] + lam * column[2])
            for f in range(nf):
                fx[f, 0], fx[f, 1] = follower_point(sq[0], sq[1], c, s,
                                                    (1.0 - lam) * hf[2 * f] + lam * column[3 + 2 * f],
                                                    (1.0 - lam) * hf[2 * f + 1] + lam * column[4 + 2 * f])
            for k in range(num):
                if fail[k, m] <= j:
                    continue  # failed earlier: its horizon is known
                o = o_pred[k, j]
                clr = math.inf
                for i in range(3):
                    clr = min(clr, clearance_of(x[2 * i] + o * lx, x[2 * i + 1] + o * ly, circles, segments,
                                                radius))
                for f in range(nf):
                    clr = min(clr, clearance_of(fx[f, 0] + o * lx, fx[f, 1] + o * ly, circles, segments,
                                                radius))
                worst[k, m] = min(worst[k, m], clr)
                if clr < margin:
                    fail[k, m] = j
    kb, mb = choose(fail, worst, offsets, state[0], w_blend, w_offset, w_change)
    o, o_rate = second_order(state[0], state[2], offsets[kb], omega, offset_rate, offset_acc, dt, -offset_max,
                             offset_max)
    lam, l_rate = second_order(state[1], state[3], mb / (BLENDS - 1), omega, blend_rate, blend_acc, dt, 0.0,
                               1.0)
    state[0], state[1], state[2], state[3] = o, lam, o_rate, l_rate
    apply_change(q, qdot, o, o_rate, lam, l_rate, column)


@inline
def apply_change(q, qdot, o, o_rate, lam, l_rate, column):  # pragma: no cover - compiled
    """q, qdot (2R,) of the plan -> the changed references (the module docstring's formulas):
    the centroid shifted by o along the path's left (-cos psiFd, sin psiFd), the shape
    (2R - 3: the triangle's, then the followers' d_k) blended by lam towards ``column``
    (2R - 3,); rates included."""
    c, s, psi_dot = math.cos(q[2]), math.sin(q[2]), qdot[2]
    q[0] -= o * c
    q[1] += o * s
    qdot[0] += -o_rate * c + o * s * psi_dot  # d(-cos psi)/dt = sin psi psi_dot
    qdot[1] += o_rate * s + o * c * psi_dot
    for j in range(column.shape[0]):  # the triangle's shape, then (R > 3) the followers' d_k
        qdot[3 + j] = (1.0 - lam) * qdot[3 + j] + l_rate * (column[j] - q[3 + j])
        q[3 + j] = (1.0 - lam) * q[3 + j] + lam * column[j]
