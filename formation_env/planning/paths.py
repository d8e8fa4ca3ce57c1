"""Centroid path of the planning layer: :class:`SinusoidPath` (x, y, psiFd and their rates).

Each coordinate is ``x0 + vx t + sum_k Ax_k sin(wx_k t + phx_k)``; the heading (Section V)
is along the path velocity, and a path whose speed may drop below
:data:`~formation_env.planning.constants.MIN_PATH_SPEED` is refused at construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_env.errors import ConfigError
from formation_env.planning._args import _check_shape, _config_array, _frozen, _times
from formation_env.planning.constants import MIN_PATH_SPEED

# Screening of paths whose speed the analytic bound cannot certify (see SinusoidPath).
_SCREEN_POINTS = (32, 512)  # coarse pass, then a fine one for what it leaves
_SCREEN_HORIZON_MAX = 3600.0  # [s]
_SCREEN_CHUNK = 1 << 12  # formations per screening chunk (memory bound)


@dataclass(frozen=True, eq=False)
class SinusoidPath:
    """Centroid path ``c(t) = offset + velocity t + sum_k A_k sin(w_k t + phi_k)`` per axis.

    Attributes (N formations, K terms per axis; axis 1 is x, y):
        offset: (N, 2) [m].
        velocity: (N, 2) constant drift [m/s].
        amplitude: (N, 2, K) [m]. Unused terms have amplitude 0.
        frequency: (N, 2, K) [rad/s] (any sign).
        phase: (N, 2, K) [rad].

    Construction guarantees the heading can be defined: each formation's speed is first
    bounded from below analytically (:meth:`speed_lower_bound`; exact for circles, lines
    and drift-dominated curves). A formation the bound cannot certify (the paper's path,
    lemniscates) is sampled at 32, then if needed 512, evenly spaced times over its longest
    period (capped at 1 h) and accepted only if the sampled minimum exceeds the Lipschitz
    margin ``max|c''| * step / 2``, which proves speed > 0 over that period (so for all t
    when the frequencies are commensurate). Otherwise ConfigError. Evaluation re-checks the
    speed at the requested times.
    """

    offset: np.ndarray
    velocity: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray

    def __post_init__(self) -> None:
        offset = _config_array(self.offset, "path offset")
        if offset.ndim != 2 or offset.shape[1] != 2 or offset.shape[0] < 1:
            raise ConfigError(f"path offset must have shape (N, 2), N >= 1, got {offset.shape}")
        n = offset.shape[0]
        velocity = _config_array(self.velocity, "path velocity")
        _check_shape(velocity, (n, 2), "path velocity")
        amplitude = _config_array(self.amplitude, "path amplitude")
        if amplitude.ndim != 3 or amplitude.shape[:2] != (n, 2):
            raise ConfigError(f"path amplitude must have shape ({n}, 2, K), got {amplitude.shape}")
        frequency = _config_array(self.frequency, "path frequency")
        _check_shape(frequency, amplitude.shape, "path frequency")
        phase = _config_array(self.phase, "path phase")
        _check_shape(phase, amplitude.shape, "path phase")
        for name, arr in (("offset", offset), ("velocity", velocity), ("amplitude", amplitude),
                          ("frequency", frequency), ("phase", phase)):
            object.__setattr__(self, name, _frozen(arr))
        self._check_speed()

    @classmethod
    def _trusted(cls, **fields: np.ndarray) -> SinusoidPath:
        """Build from already validated arrays (select/concatenate), skipping the checks."""
        obj = object.__new__(cls)
        for name, arr in fields.items():
            object.__setattr__(obj, name, _frozen(np.ascontiguousarray(arr, dtype=np.float64)))
        return obj

    @property
    def num_formations(self) -> int:
        return self.offset.shape[0]

    @property
    def num_terms(self) -> int:
        return self.amplitude.shape[2]

    def evaluate(self, t: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centroid position [m], velocity [m/s] and acceleration [m/s^2], each (N, 2).

        Args:
            t: (N,) or scalar time [s].
        """
        return self._evaluate(_times(t, self.num_formations))

    def _evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        from formation_env.planning.kernels import path_batch

        pos, vel, acc = (np.empty((t.shape[0], 2)) for _ in range(3))
        path_batch(*self._arrays(), t, pos, vel, acc)
        return pos, vel, acc

    def _arrays(self) -> tuple[np.ndarray, ...]:
        """(offset, velocity, amplitude, frequency, phase): the compiled kernels' input."""
        return self.offset, self.velocity, self.amplitude, self.frequency, self.phase

    def pose(self, t: object) -> tuple[np.ndarray, np.ndarray]:
        """Desired pose P_Fd = [xFd, yFd, psiFd] (N, 3) and its analytic rate (N, 3).

        psiFd = pi/2 - atan2(y', x') (Section V), wrapped to [-pi, pi) [rad];
        psiFd_dot = -(x' y'' - y' x'') / (x'^2 + y'^2) [rad/s].

        Raises:
            ConfigError: the path speed is below MIN_PATH_SPEED at a requested time.
        """
        return self._pose(_times(t, self.num_formations))

    def _pose(self, t: np.ndarray, q: np.ndarray | None = None,
              rate: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Into columns 0:3 of q, rate (N, >= 3) if given."""
        from formation_env.planning.kernels import pose_batch

        q = np.empty((t.shape[0], 3)) if q is None else q
        rate = np.empty((t.shape[0], 3)) if rate is None else rate
        bad = pose_batch(*self._arrays(), t, q, rate)
        if bad >= 0:
            self._raise_stopped(bad, t[bad])
        return q, rate

    def _raise_stopped(self, k: int, t: float) -> None:
        _, vel, _ = self._evaluate(np.full(self.num_formations, t))
        raise ConfigError(
            f"centroid path of formation {k} stops at t = {t:.6g} s (speed "
            f"{np.hypot(*vel[k]):.3g} m/s < {MIN_PATH_SPEED} m/s): the desired heading "
            "psiFd = atan2(dx/dt, dy/dt) is undefined there"
        )

    def speed_lower_bound(self) -> np.ndarray:
        """A certified lower bound on the centroid speed over all t [m/s], (N,).

        Term k contributes the velocity ``(ax cos(wx t + phx), ay cos(wy t + phy))`` with
        ``a = A w``; when wx == wy it traces an ellipse whose semi-axes (singular values of
        its 2x2 matrix) give its exact minimum and maximum norm, otherwise its norm lies in
        [0, hypot(ax, ay)]. The bound is the best of ``|v0| - sum_k max_k`` and, for each
        k, ``min_k - sum_{j != k} max_j - |v0|``. Values <= 0 mean "not certified" only.
        """
        aw = self.amplitude * self.frequency
        ax, ay = aw[:, 0], aw[:, 1]
        phx, phy = self.phase[:, 0], self.phase[:, 1]
        m11, m12 = ax * np.cos(phx), -ax * np.sin(phx)
        m21, m22 = ay * np.cos(phy), -ay * np.sin(phy)
        total = m11**2 + m12**2 + m21**2 + m22**2
        det2 = 2.0 * np.abs(m11 * m22 - m12 * m21)
        s_sum = np.sqrt(total + det2)  # s_max + s_min
        s_diff = np.sqrt(np.maximum(total - det2, 0.0))  # s_max - s_min
        paired = self.frequency[:, 0] == self.frequency[:, 1]
        major = np.where(paired, 0.5 * (s_sum + s_diff), np.hypot(ax, ay))
        minor = np.where(paired, 0.5 * (s_sum - s_diff), 0.0)
        drift = np.hypot(self.velocity[:, 0], self.velocity[:, 1])
        majors = np.sum(major, axis=-1)
        bound = drift - majors
        if self.num_terms:
            bound = np.maximum(bound, np.max(minor - (majors[:, None] - major), axis=-1) - drift)
        return bound

    def _check_speed(self) -> None:
        """ConfigError if some formation's speed may vanish (see the class docstring)."""
        todo = np.flatnonzero(self.speed_lower_bound() <= MIN_PATH_SPEED)
        if todo.size == 0:
            return
        # identical paths (a tiled factory plan) are screened once
        params = np.concatenate([self.velocity[todo]] + [
            getattr(self, k)[todo].reshape(todo.size, -1)
            for k in ("amplitude", "frequency", "phase")], axis=1)
        if np.all(params == params[0]):
            todo = todo[:1]
        for points in _SCREEN_POINTS:
            for start in range(0, todo.size, _SCREEN_CHUNK):
                chunk = todo[start:start + _SCREEN_CHUNK]
                ok = self._screen(chunk, points, final=points == _SCREEN_POINTS[-1])
                todo[start:start + chunk.size][ok] = -1
            todo = todo[todo >= 0]
            if todo.size == 0:
                return

    def _screen(self, idx: np.ndarray, points: int, final: bool) -> np.ndarray:
        """(len(idx),) True where sampling at ``points`` times proves speed > 0."""
        amp, freq, phase = self.amplitude[idx], self.frequency[idx], self.phase[idx]
        active = (amp != 0) & (freq != 0)
        w_min = np.min(np.where(active, np.abs(freq), np.inf), axis=(1, 2))
        horizon = np.minimum(2.0 * np.pi / w_min, _SCREEN_HORIZON_MAX)  # inf -> cap
        step = horizon / points
        t = step[:, None] * np.arange(points)  # (n, P)
        aw = amp * freq
        arg = freq[:, :, :, None] * t[:, None, None, :] + phase[..., None]  # (n, 2, K, P)
        vel = self.velocity[idx][:, :, None] + np.sum(aw[..., None] * np.cos(arg), axis=2)
        speed = np.hypot(vel[:, 0], vel[:, 1])  # (n, P)
        lipschitz = np.sum(np.hypot(aw[:, 0] * freq[:, 0], aw[:, 1] * freq[:, 1]), axis=-1)
        low = np.min(speed, axis=-1)
        ok = low - lipschitz * step / 2.0 > MIN_PATH_SPEED
        if final and not np.all(ok):
            j = int(np.argmin(ok))
            raise ConfigError(
                f"centroid path of formation {int(idx[j])} may stop (sampled speed falls to "
                f"{low[j]:.3g} m/s near t = {t[j, np.argmin(speed[j])]:.6g} s, not above the "
                f"sampling margin {lipschitz[j] * step[j] / 2:.3g} m/s): the desired heading "
                "psiFd is undefined where the speed vanishes; add a drift velocity or change "
                "the amplitudes/frequencies"
            )
        return ok

    def select(self, indices: object) -> SinusoidPath:
        idx = np.asarray(indices)
        return SinusoidPath._trusted(**{k: getattr(self, k)[idx] for k in _PATH_FIELDS})

    def padded(self, terms: int) -> SinusoidPath:
        """The same path with zero-amplitude terms appended up to ``terms`` per axis."""
        extra = terms - self.num_terms
        if extra <= 0:
            return self
        pad = ((0, 0), (0, 0), (0, extra))
        return SinusoidPath._trusted(
            offset=self.offset, velocity=self.velocity,
            **{k: np.pad(getattr(self, k), pad) for k in ("amplitude", "frequency", "phase")},
        )


_PATH_FIELDS = ("offset", "velocity", "amplitude", "frequency", "phase")
