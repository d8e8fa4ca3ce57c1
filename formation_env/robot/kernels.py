"""Compiled (numba) kernels of the robot layer: the RK4 integrator (:func:`rk4_inplace`)
and eq. 8's coefficients. Imported lazily by :mod:`formation_env.robot.dynamics` and the
simulator so that ``import formation_env`` stays cheap; see
:mod:`formation_env.robot.dynamics` for the equations."""

from __future__ import annotations

import math

import numpy as np

from formation_env._jit import inline, jit
from formation_env.geometry.kernels import SIN_COS_MAX, sin_cos, wrap

#: Robots integrated side by side. RK4's four stages are a chain of dependent operations;
#: integrating one robot at a time leaves the CPU waiting on that chain (~70 ns per robot
#: and substep here). Stepping a block of robots through each substep together gives the
#: CPU independent work to overlap: ~5x faster at N = 4096, same numbers to the last bit
#: (the operations and their order per robot are unchanged).
BLOCK = 64
#: Below this |angle| [rad] the Taylor series in :func:`_rotate` is exact to < 1e-16.
TAYLOR_MAX_ANGLE = 0.1
_R6, _R12, _R20, _R30, _R42, _R56 = 1 / 6, 1 / 12, 1 / 20, 1 / 30, 1 / 42, 1 / 56


@inline
def _derivative(cs, sn, u, w, u_ref, w_ref, c0, c1, c2, c3, c4, c5, a, L0, L1, L2, L3):  # pragma: no cover
    """(dx, dy, du, dw) of eq. 1 + eq. 8 for one robot at heading (cos, sin) = (cs, sn);
    dpsi = w. c = coefficients(theta); L0..L3 = [u, w, du, dw] maxima."""
    du = c1 * w * w - c2 * u + c0 * u_ref
    dw = -c4 * u * w - c5 * w + c3 * w_ref
    du = min(max(du, -L2), L2)
    dw = min(max(dw, -L3), L3)
    # a velocity at its bound is not pushed further. Written with & and | (no short
    # circuit) so that it compiles to selects, not jumps: 1.5x faster.
    du = 0.0 if ((u >= L0) & (du > 0.0)) | ((u <= -L0) & (du < 0.0)) else du
    dw = 0.0 if ((w >= L1) & (dw > 0.0)) | ((w <= -L1) & (dw < 0.0)) else dw
    return u * cs - a * w * sn, u * sn + a * w * cs, du, dw


@inline
def _rotate(cs, sn, d, exact):  # pragma: no cover - compiled
    """(cos, sin) of psi + d from those of psi. Unless ``exact``, |d| < TAYLOR_MAX_ANGLE is
    guaranteed by the caller and cos d, sin d come from their Taylor series to the d^8 /
    d^7 term (error < 1e-16), which saves the trig calls that would dominate the step."""
    if exact:
        sd, cd = math.sin(d), math.cos(d)
    else:
        d2 = d * d
        # multiplications by the reciprocals: a division costs ~10x a multiply, and these
        # were 24 of them per robot and substep (the integrator's largest cost)
        sd = d * (1.0 - d2 * _R6 * (1.0 - d2 * _R20 * (1.0 - d2 * _R42)))
        cd = 1.0 - d2 * 0.5 * (1.0 - d2 * _R12 * (1.0 - d2 * _R30 * (1.0 - d2 * _R56)))
    return cs * cd - sn * sd, sn * cd + cs * sd


@inline
def _substeps(X, Y, P, U, W, CS, SN, UR, WR, C, A, n, h, substeps, L0, L1, L2, L3, exact):  # pragma: no cover
    """``substeps`` RK4 steps of size h for the first n robots of a block (arrays (BLOCK,),
    C (6, BLOCK)). Called with a literal ``exact`` so that each call site compiles to a
    loop without the branch."""
    s6 = h / 6.0
    for _ in range(substeps):
        for k in range(n):
            cs, sn, u, w, ur, wr = CS[k], SN[k], U[k], W[k], UR[k], WR[k]
            c0, c1, c2, c3, c4, c5, aa = C[0, k], C[1, k], C[2, k], C[3, k], C[4, k], C[5, k], A[k]
            k1 = _derivative(cs, sn, u, w, ur, wr, c0, c1, c2, c3, c4, c5, aa, L0, L1, L2, L3)
            w1 = w
            u2, w2 = u + 0.5 * h * k1[2], w + 0.5 * h * k1[3]
            c2_, s2_ = _rotate(cs, sn, 0.5 * h * w1, exact)
            k2 = _derivative(c2_, s2_, u2, w2, ur, wr, c0, c1, c2, c3, c4, c5, aa, L0, L1, L2, L3)
            u3, w3 = u + 0.5 * h * k2[2], w + 0.5 * h * k2[3]
            c3_, s3_ = _rotate(cs, sn, 0.5 * h * w2, exact)
            k3 = _derivative(c3_, s3_, u3, w3, ur, wr, c0, c1, c2, c3, c4, c5, aa, L0, L1, L2, L3)
            u4, w4 = u + h * k3[2], w + h * k3[3]
            c4_, s4_ = _rotate(cs, sn, h * w3, exact)
            k4 = _derivative(c4_, s4_, u4, w4, ur, wr, c0, c1, c2, c3, c4, c5, aa, L0, L1, L2, L3)
            X[k] += s6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
            Y[k] += s6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
            dp = s6 * (w1 + 2.0 * w2 + 2.0 * w3 + w4)  # dpsi/dt = w at each stage
            P[k] += dp
            CS[k], SN[k] = _rotate(cs, sn, dp, exact)
            U[k] = min(max(u + s6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]), -L0), L0)
            W[k] = min(max(w + s6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]), -L1), L1)


@jit
def rk4_inplace(state, v_ref, ref_max, delta, coef, a, dt, substeps, lim, trig):  # pragma: no cover
    """Advance ``state`` (5, M) in place by dt with ``substeps`` RK4 steps (ZOH input).

    M = N formations x R robots, flattened; v_ref, ref_max, delta: (M, 2); coef: (M, 6);
    a: (M,); lim: (4,) [u_max, w_max, du_max, dw_max]. The heading's (cos, sin) is computed
    once per step (geometry's call-free :func:`~formation_env.geometry.kernels.sin_cos`, within
    2.3e-16 of libm's) and carried through the stages and substeps by exact rotations; its
    final value goes to ``trig`` (2, M) (the env step's measurement reuses it).
    """
    rk4_range(state, v_ref, ref_max, delta, coef, a, dt, substeps, lim, trig, 0, state.shape[1])


@jit
def rk4_range(state, v_ref, ref_max, delta, coef, a, dt, substeps, lim, trig, lo, hi):  # pragma: no cover
    """:func:`rk4_inplace` for robots lo..hi - 1 only (the others untouched): the env step
    run in threads gives each its own range. Each robot's numbers do not depend on which
    others share its block, so any split gives the same bits."""
    # limits as scalars: loads from an array inside the loop are repeated (aliasing), ~2.5x
    L0, L1, L2, L3 = lim[0], lim[1], lim[2], lim[3]
    h = dt / substeps
    # every stage rotates by at most h |w| <= h (w_max + h dw_max / 2) (+ a margin)
    exact = not (h * (L1 + h * L3) < TAYLOR_MAX_ANGLE)
    X = np.empty(BLOCK)
    Y = np.empty(BLOCK)
    P = np.empty(BLOCK)
    U = np.empty(BLOCK)
    W = np.empty(BLOCK)
    CS = np.empty(BLOCK)
    SN = np.empty(BLOCK)
    UR = np.empty(BLOCK)
    WR = np.empty(BLOCK)
    C = np.empty((6, BLOCK))
    A = np.empty(BLOCK)
    for start in range(lo, hi, BLOCK):
        n = min(BLOCK, hi - start)
        for k in range(n):
            m = start + k
            X[k], Y[k], P[k] = state[0, m], state[1, m], state[2, m]
            U[k], W[k] = state[3, m], state[4, m]
            # the servo accepts references up to ref_max only; then eq. 8:
            # H dv/dt + C v + F v + Delta = v_ref
            UR[k] = min(max(v_ref[m, 0], -ref_max[m, 0]), ref_max[m, 0]) - delta[m, 0]
            WR[k] = min(max(v_ref[m, 1], -ref_max[m, 1]), ref_max[m, 1]) - delta[m, 1]
            for j in range(6):
                C[j, k] = coef[m, j]
            A[k] = a[m]
        far = False
        for k in range(n):  # the headings' sin, cos: a loop without calls, vectorised
            SN[k], CS[k] = sin_cos(P[k])
            far |= not abs(P[k]) < SIN_COS_MAX
        if far:  # (never for a wrapped heading; NaN and inf are NaN either way)
            for k in range(n):
                if not abs(P[k]) < SIN_COS_MAX:
                    CS[k], SN[k] = math.cos(P[k]), math.sin(P[k])
        if exact:
            _substeps(X, Y, P, U, W, CS, SN, UR, WR, C, A, n, h, substeps, L0, L1, L2, L3, True)
        else:
            _substeps(X, Y, P, U, W, CS, SN, UR, WR, C, A, n, h, substeps, L0, L1, L2, L3, False)
        for k in range(n):
            m = start + k
            state[0, m], state[1, m] = X[k], Y[k]
            state[2, m] = wrap(P[k])
            trig[0, m], trig[1, m] = CS[k], SN[k]
            state[3, m], state[4, m] = U[k], W[k]



@inline
def coefficients_row(th, out):  # pragma: no cover - compiled
    """Eq. 8 rearranged, one robot: out = [1/th1, th3/th1, th4/th1, 1/th2, th5/th2, th6/th2]."""
    out[0], out[1], out[2] = 1.0 / th[0], th[2] / th[0], th[3] / th[0]
    out[3], out[4], out[5] = 1.0 / th[1], th[4] / th[1], th[5] / th[1]


@jit
def coefficients_batch(theta, out):  # pragma: no cover - compiled
    """theta, out: (M, 6)."""
    for m in range(theta.shape[0]):
        coefficients_row(theta[m], out[m])
