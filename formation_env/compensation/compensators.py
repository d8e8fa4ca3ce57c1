"""Dynamic compensation layer (paper Section IV): none, fixed (eq. 9), adaptive (eqs. 9-10).

Every compensator maps, per robot, the control layer's desired velocities v_d = [u_d, w_d],
their time derivative v_d_dot and the measured velocities v = [u, w] (all (N, R, 2)) to the
references v_ref sent to the robots. Eq. 9 is linear in theta:

    v_ref = H^(v_d_dot + T(v_err)) + C^ v_d + F^ v_d = G theta^,
    G = [[s1, 0, -w_d w,          u_d, 0,     0  ],
         [0,  s2, u_d w - u w_d,  0,   u w_d, w_d]],
    s1 = u_d_dot + l_u tanh(k_u/l_u u_err),  s2 = w_d_dot + l_w tanh(k_w/l_w w_err),

and eq. 10 updates theta^ with  theta^_dot = gamma G^T v_err - gamma Gamma theta^.

Discretisation of eq. 10 (one update per control period Ts):

    theta^+ = (theta^ + Ts gamma G^T v_err / n) / (1 + Ts gamma Gamma),
    n = 1 + Ts sum_j gamma_j ||G[:, j]||^2,

then th1, th2, th4, th6 are projected onto [floor, inf) so that H^ and F^ stay positive
definite (properties 1 and 3 of eq. 8), and all of theta^ onto a box around the initial
estimates (see AdaptiveCompensation). Why: a forward-Euler step of eq. 10 is a gradient
step whose loop gain is ~ Ts gamma ||G||^2; a desired-shape step makes G large and that
gain above 2, and the estimates then diverge (seen here without the normalisation n). With
n the step is bounded whatever G is, and it equals eq. 10 when Ts gamma ||G||^2 << 1 (the
smooth parts of a run). The leakage is taken implicitly, so it cannot overshoot either.
The update uses the same G as the command it follows (computed before the update).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from formation_env.compensation import kernels as _kernels
from formation_env.errors import ConfigError, InputError
from formation_env.geometry import NUM_ROBOTS
from formation_env.registry import Registry
from formation_env.robot.params import validate_theta
from formation_env.validation import require_positive_fields

__all__ = [
    "COMPENSATORS",
    "AdaptiveCompensation",
    "Compensator",
    "CompensatorGains",
    "FixedCompensation",
    "NoCompensation",
    "make_compensator",
    "regressor",
]

#: Floors of the projection on theta^ [th1 s, th2 s, -, th4, -, th6]; -inf: unconstrained.
THETA_FLOOR = (1e-3, 1e-3, -np.inf, 1e-2, -np.inf, 1e-2)


@dataclass(frozen=True)
class CompensatorGains:
    """Gains of T(v_err) in eq. 9: k_u, k_w > 0 [1/s] and saturations l_u, l_w > 0 [m/s^2, rad/s^2].

    Defaults k = 4, l = 1: the adaptive example of Martins' package 44850 (the paper gives none).
    """

    k_u: float = 4.0
    k_w: float = 4.0
    l_u: float = 1.0
    l_w: float = 1.0

    def __post_init__(self) -> None:
        require_positive_fields(self, ("k_u", "k_w", "l_u", "l_w"))

    def as_array(self) -> np.ndarray:
        """[k_u, k_w, l_u, l_w] (the compiled kernels' input)."""
        return np.array([self.k_u, self.k_w, self.l_u, self.l_w])

    def saturated_error(self, v_err: np.ndarray) -> np.ndarray:
        """T(v_err) (..., 2): [l_u tanh(k_u/l_u u_err), l_w tanh(k_w/l_w w_err)]."""
        e = np.ascontiguousarray(v_err, dtype=np.float64)
        out = np.empty(e.shape)
        _kernels.saturated_batch(e.reshape(-1, 2), self.as_array(), out.reshape(-1, 2))
        return out


def regressor(v_d: np.ndarray, v_d_dot: np.ndarray, v: np.ndarray, gains: CompensatorGains) -> np.ndarray:
    """G (..., R, 2, 6) of eq. 10 from v_d, v_d_dot, v (..., R, 2), so that eq. 9 is
    v_ref = G theta^ per robot."""
    v_d, v_d_dot, v = np.broadcast_arrays(*(np.asarray(z, dtype=np.float64) for z in (v_d, v_d_dot, v)))
    G = np.empty(v_d.shape[:-1] + (2, 6))
    robots = v_d.shape[-2]
    flat = [np.ascontiguousarray(z).reshape(-1, robots, 2) for z in (v_d, v_d_dot, v)]
    _kernels.regressor_batch(*flat, gains.as_array(), G.reshape(-1, robots, 2, 6))
    return G


def _check(name: str, arr: np.ndarray, shape: tuple[int, ...]) -> None:
    if arr.shape != shape:
        raise InputError(f"{name} must have shape {shape}, got {arr.shape}")


class Compensator(ABC):
    """One interface for the compensation layer; a learned policy can sit here too.

    Two ways to run: ``__call__`` (numpy, any code: what :class:`MultiLayerController` and
    the baseline policy call), and, for the env's ``residual`` action layer, inside the
    compiled env step, which needs :meth:`kernel_args`: the compiled kernel kind and its
    arrays. A compensator without them (None, the default) cannot sit under the env's
    residual: the env refuses it with a ConfigError rather than run something else.
    """

    #: short name used in tables and the CLI
    name: str = "compensator"

    def reset(self, num_formations: int, indices: np.ndarray | None = None) -> None:  # noqa: B027
        """Start new episodes for the given formations (default: all). Stateless by default."""

    @abstractmethod
    def __call__(self, v_d: np.ndarray, v_d_dot: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        """v_ref (N, R, 2) from v_d, v_d_dot, v (each (N, R, 2)); dt = Ts [s]."""

    @property
    def theta_hat(self) -> np.ndarray | None:
        """Current estimates (N, R, 6), or None for a compensator without a model."""
        return None

    def kernel_args(self) -> tuple | None:
        """(kind, theta^ (N, R, 6), bounds (N, 2, R, 6), adapt (12,), gains (4,)) for the
        compiled :func:`formation_env.compensation.kernels.compensate` (state updated in place
        by the kernel), after :meth:`reset`; None: no compiled form (the default)."""
        return None


class NoCompensation(Compensator):
    """v_ref = v_d: the compensation layer switched off (the paper's first simulation)."""

    name = "none"

    def __init__(self) -> None:
        self._args: tuple | None = None

    def reset(self, num_formations: int, indices: np.ndarray | None = None) -> None:
        if self._args is None or self._args[1].shape[0] != num_formations:
            n = num_formations
            # zero robots: never read (kind NONE), and so right for any robot count
            self._args = (_kernels.NONE, np.zeros((n, 0, 6)), np.zeros((n, 2, 0, 6)), np.zeros(12),
                          np.ones(4))

    def kernel_args(self) -> tuple | None:
        """Kind NONE (v_ref = v_d) with placeholder arrays (unread), after :meth:`reset`."""
        return self._args

    def __call__(self, v_d: np.ndarray, v_d_dot: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        return np.asarray(v_d, dtype=np.float64).copy()


class FixedCompensation(Compensator):
    """Eq. 9 with constant estimates theta^ (the paper's second simulation).

    Args:
        theta_hat: (6,), (R, 6) or (N, R, 6) estimates (N broadcast at reset); eqs. 9-10 are
            per robot, so R is any count (theta_hat's; for a (6,) row, ``num_robots``).
        gains: T(v_err) gains.
        num_robots: R for a (6,) theta_hat (default 3, the paper's triangle); with a robot
            axis in theta_hat it must agree with it (None: theta_hat's).
    """

    name = "fixed"

    def __init__(self, theta_hat: np.ndarray, gains: CompensatorGains | None = None,
                 num_robots: int | None = None) -> None:
        theta_hat = np.asarray(theta_hat, dtype=np.float64)
        if theta_hat.shape[-1:] != (6,) or not np.isfinite(theta_hat).all():
            raise ConfigError(f"theta_hat must be finite with shape (..., 6), got {theta_hat.shape}")
        validate_theta(theta_hat)
        robots = theta_hat.shape[-2] if theta_hat.ndim >= 2 else NUM_ROBOTS
        if num_robots is not None:
            if isinstance(num_robots, bool) or not isinstance(num_robots, (int, np.integer)) \
                    or num_robots < 1 or (theta_hat.ndim >= 2 and num_robots != robots):
                raise ConfigError(f"num_robots must be an int >= 1 matching theta_hat's robots, got "
                                  f"{num_robots!r} for theta_hat of shape {theta_hat.shape}")
            robots = int(num_robots)
        self.theta0 = theta_hat
        self.gains = gains or CompensatorGains()
        self._args: tuple | None = None
        self._theta = (np.broadcast_to(theta_hat, (1, robots, 6)).copy() if theta_hat.ndim < 3
                       else theta_hat.copy())

    @property
    def num_robots(self) -> int:
        """R, the robots per formation the estimates are for."""
        return self._theta.shape[1]

    def reset(self, num_formations: int, indices: np.ndarray | None = None) -> None:
        base = np.broadcast_to(self.theta0, (num_formations, self.num_robots, 6))
        if indices is None or self._theta.shape[0] != num_formations:
            self._theta = base.copy()
        else:
            self._theta[indices] = base[indices]

    @property
    def theta_hat(self) -> np.ndarray:
        return self._theta.copy()

    #: compiled kernel kind (formation_env.control.kernels.FIXED / ADAPTIVE)
    _kind = _kernels.FIXED

    def kernel_args(self) -> tuple:
        """(kind, theta^ (N, 3, 6), bounds (N, 2, 3, 6), adapt (12,), gains (4,)) for
        :func:`formation_env.control.kernels.compensate`; theta^ is this object's state, updated in
        place by the kernel. Cached until the next reset."""
        if self._args is None or self._args[1] is not self._theta:
            self._args = (self._kind, self._theta, self._bounds(), self._adapt_params(),
                          self.gains.as_array())
        return self._args

    def _bounds(self) -> np.ndarray:
        return np.zeros((self._theta.shape[0], 2, *self._theta.shape[1:]))  # no update, no projection

    def _adapt_params(self) -> np.ndarray:
        return np.zeros(12)

    def __call__(self, v_d: np.ndarray, v_d_dot: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
        """v_ref of eq. 9 for the current estimates (then, for AdaptiveCompensation, the
        update of eq. 10)."""
        v_d, v_d_dot, v = (np.ascontiguousarray(z, dtype=np.float64) for z in (v_d, v_d_dot, v))
        n, robots = self._theta.shape[:2]
        for name, arr in (("v_d", v_d), ("v_d_dot", v_d_dot), ("v", v)):
            _check(name, arr, (n, robots, 2))
        kind, theta, bounds, adapt, gains = self.kernel_args()
        v_ref = np.empty((n, robots, 2))
        _kernels.compensate_batch(kind, theta, bounds, adapt, v_d, v_d_dot, v, float(dt), gains, v_ref)
        return v_ref


class AdaptiveCompensation(FixedCompensation):
    """Eq. 9 with the robust update law of eq. 10 (the paper's third simulation).

    Args:
        theta_hat: initial estimates, as FixedCompensation.
        gains: T(v_err) gains.
        gamma: (6,) adaptation gains (diagonal of gamma), > 0.
        Gamma: (6,) leakage (diagonal of Gamma), > 0; eq. 10's leakage rate is gamma * Gamma.
        floor: projection floors on theta^ (default :data:`THETA_FLOOR`).
        box: projection of theta^ onto a box around the initial estimates theta0 (see
            below), None: off. Why: at Ts = 0.1 s the inner loop of eq. 9 is
            stable only while th2^ k_w Ts / th2 stays below ~2; a robot's saturation or
            a shape step can push the estimates past that, the loop then chatters and the
            chatter drives th2^ further up (seen here: th2^ 0.25 -> 9, then overflow
            without actuator limits). Projection onto a known box is the standard robust
            fix (Ioannou & Sun, Robust Adaptive Control, ch. 8); box = 4 keeps the paper's
            40 %-wrong estimates inside the stable region.
    The box: see :meth:`_bounds`.
    Defaults: gamma = diag(1.7, 1.1, 0.5, 0.3, 0.01, 0.5) and gamma Gamma =
    diag(0.0005, 0.001, 0.001, 0.00006, 0.001, 0.001), from Martins' package 44850.
    """

    name = "adaptive"

    def __init__(
        self,
        theta_hat: np.ndarray,
        gains: CompensatorGains | None = None,
        gamma: tuple[float, ...] = (1.7, 1.1, 0.5, 0.3, 0.01, 0.5),
        Gamma: tuple[float, ...] | None = None,
        floor: tuple[float, ...] = THETA_FLOOR,
        box: float | None = 4.0,
        num_robots: int | None = None,
    ) -> None:
        super().__init__(theta_hat, gains, num_robots)
        if box is not None and not box > 1.0:
            raise ConfigError(f"box must be > 1 (or None), got {box!r}")
        self.box = box
        self.gamma = np.asarray(gamma, dtype=np.float64)
        leak = np.array([0.0005, 0.001, 0.001, 0.00006, 0.001, 0.001])
        self.Gamma = leak / self.gamma if Gamma is None else np.asarray(Gamma, dtype=np.float64)
        for name, arr in (("gamma", self.gamma), ("Gamma", self.Gamma)):
            if arr.shape != (6,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise ConfigError(f"{name} must be 6 finite values > 0 (positive definite), got {arr}")
        self.floor = np.asarray(floor, dtype=np.float64)

    _kind = _kernels.ADAPTIVE

    def _adapt_params(self) -> np.ndarray:
        """[gamma (6), gamma Gamma (6)], see _kernels.compensate."""
        return np.concatenate([self.gamma, self.gamma * self.Gamma])

    def _bounds(self) -> np.ndarray:
        """(N, 2, R, 6) projection set [lower, upper] of theta^: the floors, and the box
        th1, th2, th4, th6 in [th0 / box, box th0], th3, th5 in +- box max(|th0|, 0.05)
        (th0: the initial estimates) unless box is None."""
        shape = self._theta.shape  # (N, R, 6)
        mag = np.abs(np.broadcast_to(self.theta0, shape))
        lo = np.broadcast_to(self.floor, shape).copy()
        hi = np.full(shape, np.inf)
        if self.box is not None:
            signed = np.zeros(6, dtype=bool)
            signed[[2, 4]] = True
            span = self.box * np.maximum(mag, 0.05)
            lo = np.maximum(lo, np.where(signed, -span, mag / self.box))
            hi = np.where(signed, span, mag * self.box)
        return np.ascontiguousarray(np.stack([lo, hi], axis=1))


def _none(theta_hat: np.ndarray, gains: CompensatorGains | None = None) -> NoCompensation:
    return NoCompensation()


#: The compensation layers by name, in the paper's order (its three simulations). Each
#: entry builds one from the initial estimates theta^ (..., 6), the T(v_err) gains and,
#: for "adaptive", AdaptiveCompensation's keywords. The one list of these names:
#: ``residual_base``, ``reproduce``, ``evaluate`` and the CLI choices all read it.
COMPENSATORS: Registry = Registry("compensator", [
    ("none", _none),
    ("fixed", FixedCompensation),
    ("adaptive", AdaptiveCompensation),
])


def make_compensator(method: str, theta_hat: np.ndarray, gains: CompensatorGains | None = None,
                     **adaptive_kwargs) -> Compensator:
    """A compensation layer by name (:data:`COMPENSATORS`): "none", "fixed" (eq. 9 with
    ``theta_hat``) or "adaptive" (eqs. 9-10 from ``theta_hat``; ``adaptive_kwargs`` go to
    AdaptiveCompensation)."""
    factory = COMPENSATORS.resolve(method)
    if adaptive_kwargs and method != "adaptive":
        raise ConfigError(f"compensator {method!r} takes no options, got {sorted(adaptive_kwargs)}")
    return factory(theta_hat, gains, **adaptive_kwargs)
