"""Control layer (paper Section III-B) and the conversion to robot velocities.

Formation controller, eq. 6:  q_dot_ref = q_dot_des + kappa q_err,  q_err = q_des - q,
with an individual gain per formation variable (the paper's point: pose or shape can be
prioritised), psi error wrapped to [-pi, pi), and an optional saturation of kappa q_err.

Conversion (Fig. 1, blocks J^-1 and K_r^-1): x_dot_ref = J^-1(q) q_dot_ref, then per robot
eq. 2: v_d = K_ri^-1 h_dot_i, i.e. u_d = cos(psi) x' + sin(psi) y', w_d = (-sin(psi) x' +
cos(psi) y') / a.

The arithmetic is compiled once in :mod:`formation_env.control.kernels` (also inlined in the env's step
kernel); these functions validate nothing and loop it over the batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_env.control import kernels as _kernels
from formation_env.errors import ConfigError
from formation_env.geometry import NUM_ROBOTS

__all__ = ["FormationController", "formation_error", "robot_velocities"]


def _rows(arr: np.ndarray, width: int) -> np.ndarray:
    return np.ascontiguousarray(arr, dtype=np.float64).reshape(-1, width)


def formation_error(q_des: np.ndarray, q: np.ndarray) -> np.ndarray:
    """q_err = q_des - q (..., 6) with the heading difference wrapped to [-pi, pi)."""
    q_des, q = np.broadcast_arrays(np.asarray(q_des, dtype=np.float64), np.asarray(q, dtype=np.float64))
    out = np.empty(q.shape)
    _kernels.error_batch(_rows(q_des, 6), _rows(q, 6), out.reshape(-1, 6))
    return out


@dataclass(frozen=True)
class FormationController:
    """Eq. 6 with diagonal gains.

    Attributes:
        kappa: (6,) positive gains [1/s] for [xF, yF, psiF, pF, qF, betaF].
        saturation: optional (6,) bound on |kappa q_err| (units of q per second); None: off.
    """

    kappa: tuple[float, ...] = (1.0,) * 6
    saturation: tuple[float, ...] | None = None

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

    def __call__(self, q: np.ndarray, q_des: np.ndarray, q_des_dot: np.ndarray) -> np.ndarray:
        """q_dot_ref (..., 6) from the measured q and the planning layer's q_des, q_des_dot."""
        q, q_des, q_des_dot = np.broadcast_arrays(*(np.asarray(z, dtype=np.float64)
                                                    for z in (q, q_des, q_des_dot)))
        out = np.empty(q.shape)
        _kernels.control_batch(_rows(q, 6), _rows(q_des, 6), _rows(q_des_dot, 6), self.gain_array,
                               self.saturation_array, out.reshape(-1, 6))
        return out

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
    """Formation velocities to robot velocity references v_d (N, 3, 2) [m/s, rad/s].

    Args:
        q: (N, 6) measured formation pose and shape (J^-1 is evaluated there).
        q_dot_ref: (N, 6) eq. 6's output.
        psi: (N, 3) measured robot headings [rad].
        a: (3,) or (N, 3) point-of-interest offsets [m].
    Degenerate measured shapes do not raise here (check=False): the env flags them.
    J^-1 is the paper's triangle's (eqs. 3-5): 6 formation velocities to its 3 robots.
    """
    q = _rows(q, 6)
    n = q.shape[0]
    out = np.empty((n, NUM_ROBOTS, 2))
    a = np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=np.float64), (n, NUM_ROBOTS)))
    _kernels.velocities_batch(q, _rows(q_dot_ref, 6), _rows(psi, NUM_ROBOTS), a, out)
    return out
