"""Compiled (numba) kernel of the robot layer. Imported lazily by :mod:`formation_env.dynamics`
so that ``import formation_env`` stays cheap; see that module for the equations."""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, inline="always")
def _derivative(cs, sn, u, w, u_ref, w_ref, c, a, lim):  # pragma: no cover - compiled
    """(dx, dy, du, dw) of eq. 1 + eq. 8 for one robot at heading (cos, sin) = (cs, sn);
    dpsi = w. lim = [u, w, du, dw] maxima."""
    du = c[1] * w * w - c[2] * u + c[0] * u_ref
    dw = -c[4] * u * w - c[5] * w + c[3] * w_ref
    du = min(max(du, -lim[2]), lim[2])
    dw = min(max(dw, -lim[3]), lim[3])
    if (u >= lim[0] and du > 0.0) or (u <= -lim[0] and du < 0.0):
        du = 0.0
    if (w >= lim[1] and dw > 0.0) or (w <= -lim[1] and dw < 0.0):
        dw = 0.0
    return u * cs - a * w * sn, u * sn + a * w * cs, du, dw


@nb.njit(cache=True, inline="always")
def _rotate(cs, sn, d):  # pragma: no cover - compiled
    """(cos, sin) of psi + d from those of psi. For |d| < 0.1 rad (every RK4 stage at the
    Pioneer's |w| <= 1.745 rad/s and h = 25 ms has |d| <= 0.044) the Taylor series of
    cos d, sin d to the d^7 / d^8 term is exact to < 1e-16, and saves the trig calls that
    dominate the step (numpy-free, but float64 sin/cos still cost ~15 ns here)."""
    if abs(d) < 0.1:
        d2 = d * d
        sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0)))
        cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0)))
    else:
        sd, cd = math.sin(d), math.cos(d)
    return cs * cd - sn * sd, sn * cd + cs * sd


@nb.njit(cache=True)
def rk4_inplace(state, v_ref, ref_max, delta, coef, a, dt, substeps, lim):  # pragma: no cover
    """Advance ``state`` (5, N, 3) in place by dt with ``substeps`` RK4 steps (ZOH input)."""
    h = dt / substeps
    for i in range(state.shape[1]):
        for j in range(state.shape[2]):
            x, y, p = state[0, i, j], state[1, i, j], state[2, i, j]
            u, w = state[3, i, j], state[4, i, j]
            # the servo accepts references up to ref_max only; then eq. 8:
            # H dv/dt + C v + F v + Delta = v_ref
            ur = min(max(v_ref[i, j, 0], -ref_max[i, j, 0]), ref_max[i, j, 0]) - delta[i, j, 0]
            wr = min(max(v_ref[i, j, 1], -ref_max[i, j, 1]), ref_max[i, j, 1]) - delta[i, j, 1]
            c = coef[i, j]
            aa = a[i, j]
            for _ in range(substeps):
                cs, sn = math.cos(p), math.sin(p)
                k1 = _derivative(cs, sn, u, w, ur, wr, c, aa, lim)
                w1 = w
                u2, w2 = u + 0.5 * h * k1[2], w + 0.5 * h * k1[3]
                c2, s2 = _rotate(cs, sn, 0.5 * h * w1)
                k2 = _derivative(c2, s2, u2, w2, ur, wr, c, aa, lim)
                u3, w3 = u + 0.5 * h * k2[2], w + 0.5 * h * k2[3]
                c3, s3 = _rotate(cs, sn, 0.5 * h * w2)
                k3 = _derivative(c3, s3, u3, w3, ur, wr, c, aa, lim)
                u4, w4 = u + h * k3[2], w + h * k3[3]
                c4, s4 = _rotate(cs, sn, h * w3)
                k4 = _derivative(c4, s4, u4, w4, ur, wr, c, aa, lim)
                s = h / 6.0
                x += s * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
                y += s * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
                p += s * (w1 + 2.0 * w2 + 2.0 * w3 + w4)  # dpsi/dt = w at each stage
                u += s * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
                w += s * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
                u = min(max(u, -lim[0]), lim[0])
                w = min(max(w, -lim[1]), lim[1])
            state[0, i, j], state[1, i, j] = x, y
            state[2, i, j] = (p + math.pi) % (2.0 * math.pi) - math.pi
            state[3, i, j], state[4, i, j] = u, w


def warm_up() -> None:
    """Compile (or load from cache) the kernel once."""
    z = np.zeros((5, 1, 3))
    rk4_inplace(z, np.zeros((1, 3, 2)), np.ones((1, 3, 2)), np.zeros((1, 3, 2)), np.ones((1, 3, 6)),
                np.ones((1, 3)), 0.1, 1, np.full(4, np.inf))
