"""Control layer (paper Section III-B) and the conversion to robot velocities.

Formation controller, eq. 6:  q_dot_ref = q_dot_des + kappa q_err,  q_err = q_des - q,
with an individual gain per formation variable (the paper's point: pose or shape can be
prioritised), psi error wrapped to [-pi, pi), and an optional saturation of kappa q_err.

Conversion (Fig. 1, blocks J^-1 and K_r^-1): x_dot_ref = J^-1(q) q_dot_ref, then per robot
eq. 2: v_d = K_ri^-1 h_dot_i, i.e. u_d = cos(psi) x' + sin(psi) y', w_d = (-sin(psi) x' +
cos(psi) y') / a.

The arithmetic is compiled once in :mod:`formation_env.control.kernels` (also inlined in the env's step
kernel); these functions validate nothing and loop it over the batch.

R robots (the paper's future work; :mod:`formation_env.geometry.cluster`): q has 2R entries,
the triangle's six (eqs. 3-5, computed as for R = 3) and each further robot's place d_k in
the triangle's frame. Eq. 6 keeps its form, a diagonal gain per entry (the followers' from
``FormationController.follower_kappa``); only psiF and betaF are angles (wrapped), the d_k are
lengths. J^-1 is :func:`formation_env.geometry.inverse_jacobian_n` (block lower-triangular);
eq. 2 is per robot. q of width 6 runs exactly the R = 3 code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_env.control import kernels as _kernels
from formation_env.errors import ConfigError, InputError
from formation_env.geometry import NUM_ROBOTS, inverse_jacobian_n

__all__ = ["FormationController", "formation_error", "robot_velocities"]


def _rows(arr: np.ndarray, width: int) -> np.ndarray:
    return np.ascontiguousarray(arr, dtype=np.float64).reshape(-1, width)


def _width(q: np.ndarray) -> int:
    """2R, the entries of q (R >= 3 robots: 6, 8, 10, ...)."""
    w = q.shape[-1] if q.ndim else 0
    if w < 6 or w % 2:
        raise InputError(f"q must have 2R >= 6 entries (R >= 3 robots) on its last axis, got shape "
                         f"{q.shape}")
    return w


def formation_error(q_des: np.ndarray, q: np.ndarray) -> np.ndarray:
    """q_err = q_des - q (..., 2R) with the heading difference wrapped to [-pi, pi) (the
    followers' d_k of R > 3 robots are lengths: plain differences)."""
    q_des, q = np.broadcast_arrays(np.asarray(q_des, dtype=np.float64), np.asarray(q, dtype=np.float64))
    w = _width(q)
    out = np.empty(q.shape)
    if w == 6:
        _kernels.error_batch(_rows(q_des, 6), _rows(q, 6), out.reshape(-1, 6))
    else:
        out[..., :6] = formation_error(q_des[..., :6], q[..., :6])
        out[..., 6:] = q_des[..., 6:] - q[..., 6:]
    return out


@dataclass(frozen=True)
class FormationController:
    """Eq. 6 with diagonal gains.

    Attributes:
        kappa: (6,) positive gains [1/s] for [xF, yF, psiF, pF, qF, betaF].
        saturation: optional (6,) bound on |kappa q_err| (units of q per second); None: off.
        follower_kappa: gain [1/s] of the followers' d_k (R > 3 robots); None: kappa[3],
            pF's (d_k, like pF, is a length in the formation frame). Their saturation is
            saturation[3]'s.
    """

    kappa: tuple[float, ...] = (1.0,) * 6
    saturation: tuple[float, ...] | None = None
    follower_kappa: float | None = None

    def __post_init__(self) -> None:
        kappa = tuple(float(k) for k in self.kappa)
        if len(kappa) != 6 or not all(np.isfinite(kappa)) or min(kappa) <= 0:
            raise ConfigError(f"kappa must be 6 finite gains > 0 (positive definite), got {self.kappa}")
        object.__setattr__(self, "kappa", kappa)
        if self.saturation is not None:
            sat = tuple(float(s) for s in self.saturation)
            if len(sat) != 6 or min(sat) <= 0 or not all(v == v for v in sat):
                raise ConfigError(f"saturation must be 6 values > 0 (inf allowed), got {self.saturation}")
            object.__setattr__(self, "saturation", sat)
        if self.follower_kappa is not None:
            k_f = float(self.follower_kappa)
            if not np.isfinite(k_f) or k_f <= 0:
                raise ConfigError(f"follower_kappa must be a finite gain > 0, got {self.follower_kappa!r}")
            object.__setattr__(self, "follower_kappa", k_f)

    def __call__(self, q: np.ndarray, q_des: np.ndarray, q_des_dot: np.ndarray) -> np.ndarray:
        """q_dot_ref (..., 2R) from the measured q and the planning layer's q_des, q_des_dot."""
        q, q_des, q_des_dot = np.broadcast_arrays(*(np.asarray(z, dtype=np.float64)
                                                    for z in (q, q_des, q_des_dot)))
        w = _width(q)
        out = np.empty(q.shape)
        if w == 6:
            _kernels.control_batch(_rows(q, 6), _rows(q_des, 6), _rows(q_des_dot, 6), self.gain_array,
                                   self.saturation_array, out.reshape(-1, 6))
            return out
        out[..., :6] = self(q[..., :6], q_des[..., :6], q_des_dot[..., :6])
        gains, sat = self.entry_gains(w // 2)
        err = q_des[..., 6:] - q[..., 6:]
        out[..., 6:] = q_des_dot[..., 6:] + np.clip(gains[6:] * err, -sat[6:], sat[6:])
        return out

    def entry_gains(self, num_robots: int) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 6's gain [1/s] and saturation per entry of q (2R,) for R robots: kappa and
        saturation's six, then for each follower entry d_k the follower gain (kappa[3],
        pF's, unless ``follower_kappa``) and saturation[3]."""
        extra = 2 * num_robots - 6
        k_f = self.kappa[3] if self.follower_kappa is None else self.follower_kappa
        sat = self.saturation_array
        return (np.concatenate([self.gain_array, np.full(extra, k_f)]),
                np.concatenate([sat, np.full(extra, sat[3])]))

    @property
    def gain_array(self) -> np.ndarray:
        """kappa as a (6,) array [1/s]."""
        return np.asarray(self.kappa, dtype=np.float64)

    @property
    def saturation_array(self) -> np.ndarray:
        """The saturation as a (6,) array (inf where there is none)."""
        if self.saturation is None:
            return np.full(6, np.inf)
        return np.asarray(self.saturation, dtype=np.float64)


def robot_velocities(q: np.ndarray, q_dot_ref: np.ndarray, psi: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Formation velocities to robot velocity references v_d (N, R, 2) [m/s, rad/s].

    Args:
        q: (N, 2R) measured formation pose and shape (J^-1 is evaluated there).
        q_dot_ref: (N, 2R) eq. 6's output.
        psi: (N, R) measured robot headings [rad].
        a: (R,) or (N, R) point-of-interest offsets [m].
    Degenerate measured shapes do not raise here (check=False): the env flags them.
    J^-1 is the paper's triangle's (eqs. 3-5) for R = 3, else
    :func:`formation_env.geometry.inverse_jacobian_n`.
    """
    w = _width(np.asarray(q))
    r = w // 2
    q = _rows(q, w)
    n = q.shape[0]
    out = np.empty((n, r, 2))
    a = np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=np.float64), (n, r)))
    if r == NUM_ROBOTS:
        _kernels.velocities_batch(q, _rows(q_dot_ref, 6), _rows(psi, NUM_ROBOTS), a, out)
        return out
    xd = np.einsum("nij,nj->ni", inverse_jacobian_n(q, check=False), _rows(q_dot_ref, w))
    _kernels.point_velocities_batch(np.ascontiguousarray(xd), _rows(psi, r), a, out)
    return out
