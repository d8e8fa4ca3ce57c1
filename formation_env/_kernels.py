"""Compiled (numba) kernel of the robot layer. Imported lazily by :mod:`formation_env.dynamics`
so that ``import formation_env`` stays cheap; see that module for the equations."""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, inline="always")
def _derivative(psi, u, w, u_ref, w_ref, c, a, lim):  # pragma: no cover - compiled
    """(dx, dy, dpsi, du, dw) of eq. 1 + eq. 8 for one robot; lim = [u, w, du, dw] maxima."""
    cs, sn = math.cos(psi), math.sin(psi)
    du = c[1] * w * w - c[2] * u + c[0] * u_ref
    dw = -c[4] * u * w - c[5] * w + c[3] * w_ref
    du = min(max(du, -lim[2]), lim[2])
    dw = min(max(dw, -lim[3]), lim[3])
    if (u >= lim[0] and du > 0.0) or (u <= -lim[0] and du < 0.0):
        du = 0.0
    if (w >= lim[1] and dw > 0.0) or (w <= -lim[1] and dw < 0.0):
        dw = 0.0
    return u * cs - a * w * sn, u * sn + a * w * cs, w, du, dw


@nb.njit(cache=True)
def rk4_inplace(state, v_ref, delta, coef, a, dt, substeps, lim):  # pragma: no cover - compiled
    """Advance ``state`` (5, N, 3) in place by dt with ``substeps`` RK4 steps (ZOH input)."""
    h = dt / substeps
    for i in range(state.shape[1]):
        for j in range(state.shape[2]):
            x, y, p = state[0, i, j], state[1, i, j], state[2, i, j]
            u, w = state[3, i, j], state[4, i, j]
            # the servo accepts references within the velocity limits only; then eq. 8:
            # H dv/dt + C v + F v + Delta = v_ref
            ur = min(max(v_ref[i, j, 0], -lim[0]), lim[0]) - delta[i, j, 0]
            wr = min(max(v_ref[i, j, 1], -lim[1]), lim[1]) - delta[i, j, 1]
            c = coef[i, j]
            aa = a[i, j]
            for _ in range(substeps):
                k1 = _derivative(p, u, w, ur, wr, c, aa, lim)
                k2 = _derivative(p + 0.5 * h * k1[2], u + 0.5 * h * k1[3], w + 0.5 * h * k1[4],
                                 ur, wr, c, aa, lim)
                k3 = _derivative(p + 0.5 * h * k2[2], u + 0.5 * h * k2[3], w + 0.5 * h * k2[4],
                                 ur, wr, c, aa, lim)
                k4 = _derivative(p + h * k3[2], u + h * k3[3], w + h * k3[4], ur, wr, c, aa, lim)
                s = h / 6.0
                x += s * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
                y += s * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
                p += s * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
                u += s * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
                w += s * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
                u = min(max(u, -lim[0]), lim[0])
                w = min(max(w, -lim[1]), lim[1])
            state[0, i, j], state[1, i, j] = x, y
            state[2, i, j] = (p + math.pi) % (2.0 * math.pi) - math.pi
            state[3, i, j], state[4, i, j] = u, w


def warm_up() -> None:
    """Compile (or load from cache) the kernel once."""
    z = np.zeros((5, 1, 3))
    rk4_inplace(z, np.zeros((1, 3, 2)), np.zeros((1, 3, 2)), np.ones((1, 3, 6)),
                np.ones((1, 3)), 0.1, 1, np.full(4, np.inf))
