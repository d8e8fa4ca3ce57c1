"""Off-line Planning Layer (paper Sections II and V): desired pose/shape q_des(t) and its rate.

The layer hands the Control Layer ``q_des = [xFd, yFd, psiFd, pFd, qFd, betaFd]`` and its
analytic time derivative ``q_des_dot`` (eq. 6 uses both), for a batch of N formations that
may each follow different trajectory parameters, at per-formation times ``t`` (N,) [s].
Everything is float64 numpy, vectorised over formations: an evaluation is a handful of
array operations whatever N is.

* Centroid path, :class:`SinusoidPath`: each coordinate is
  ``x(t) = x0 + vx t + sum_k Ax_k sin(wx_k t + phx_k)`` (same for y), with analytic first
  and second derivatives. This family covers the paper's path (``x = 0.2 t``,
  ``y = 4 cos(pi t / 30)``, Section V), circles, the lemniscate of Gerono
  (``x = A sin wt, y = B sin 2wt``), straight lines and random smooth curves.
* Heading (Section V): ``psiFd = pi/2 - atan2(dy/dt, dx/dt) = atan2(dx/dt, dy/dt)``, i.e.
  measured clockwise from +y like psiF of eq. 3 (see :mod:`formation_env.geometry`), so
  R1 is placed ahead of the centroid along the path velocity. Wrapped to [-pi, pi).
  Its rate is ``psiFd_dot = -(x' y'' - y' x'') / (x'^2 + y'^2)``. The heading is undefined
  where the path speed vanishes: paths are screened at construction and every evaluation
  raises :class:`~formation_env.errors.ConfigError` if the speed drops below
  :data:`MIN_PATH_SPEED`.
* Shape, :class:`ShapeSchedule`: piecewise-constant ``[pF, qF, betaF]`` with switching
  times, either as steps (``transition = 0``, derivative 0, as the paper) or with a C2
  quintic smoothstep of duration ``transition`` [s] centred on each switch time.

:class:`FormationPlan` combines the two; factories build the paper's plan, circles,
lemniscates, lines and per-formation random plans (:func:`random_plan`, reproducible per
formation seed whatever the batch size). :func:`make_plan` dispatches by name.

* User-defined tasks, :class:`TrajectoryTable`: any ``fn(t) -> (q_des, q_des_dot)``
  tabulated on the control grid t_k = k Ts (:func:`tabulate`); a formation of a plan may
  follow such a table instead of its path and schedule, and the env step then reads row k
  at step k, i.e. fn(k Ts) exactly. :func:`waypoint_trajectory` builds such an fn: a C1
  cubic Hermite (Catmull-Rom) spline through centroid waypoints, the heading along it as
  above, shapes keyframed with the quintic smoothstep, every rate analytic.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from formation_env.errors import ConfigError, DegenerateFormationError, InputError
from formation_env.geometry import infeasible_shape_mask
from formation_env.rng import STREAM_RESET, entropy_seed, uniform
from formation_env.validation import as_finite_array, config_real

__all__ = [
    "FAMILIES",
    "GRID_SNAP",
    "MIN_PATH_SPEED",
    "PAPER_DURATION",
    "PAPER_SHAPES",
    "PAPER_SWITCH_TIMES",
    "PLAN_NAMES",
    "FormationPlan",
    "PlanTable",
    "ShapeSchedule",
    "SinusoidPath",
    "TrajectoryTable",
    "WaypointTrajectory",
    "circle_plan",
    "lemniscate_plan",
    "line_plan",
    "make_plan",
    "paper_plan",
    "paper_schedule",
    "random_plan",
    "tabulate",
    "waypoint_trajectory",
]

#: Below this centroid speed [m/s] the desired heading psiFd is considered undefined.
MIN_PATH_SPEED = 1e-6

#: Section V: initial/final shape [1 m, 1 m, pi/3], and [0.75 m, 1.5 m, pi/6] in between.
PAPER_SHAPES = ((1.0, 1.0, np.pi / 3), (0.75, 1.5, np.pi / 6), (1.0, 1.0, np.pi / 3))
#: Section V: the shape switches for 14 s < t < 46 s.
PAPER_SWITCH_TIMES = (14.0, 46.0)
#: Duration of the paper's run [s]. Not stated in the paper; inferred from one period of
#: y_Fd = 4 cos(pi t / 30) and the switch times symmetric about 30 s.
PAPER_DURATION = 60.0

#: Path families :func:`random_plan` draws from.
FAMILIES = ("circle", "lemniscate", "line", "smooth")

# Screening of paths whose speed the analytic bound cannot certify (see SinusoidPath).
_SCREEN_POINTS = (32, 512)  # coarse pass, then a fine one for what it leaves
_SCREEN_HORIZON_MAX = 3600.0  # [s]
_SCREEN_CHUNK = 1 << 12  # formations per screening chunk (memory bound)


# --------------------------------------------------------------------------------------
# validation helpers


def _config_array(value: object, name: str) -> np.ndarray:
    """float64 copy of a configuration array; ConfigError on non-numeric or NaN/inf."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be numeric: {exc}") from None
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ConfigError(f"{name} contains NaN or inf (first at index {bad})")
    return arr


def _check_shape(arr: np.ndarray, shape: tuple[int, ...], name: str) -> None:
    if arr.shape != shape:
        raise ConfigError(f"{name} must have shape {shape}, got {arr.shape}")


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def _times(t: object, n: int) -> np.ndarray:
    """Evaluation times [s] as (n,) float64: a scalar broadcasts, NaN/inf or bad shape raise."""
    arr = as_finite_array(t, "t (time)")
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise InputError(f"t (time) must be a scalar or have shape ({n},), got {arr.shape}")
    return arr


def _positive(value: object, name: str) -> np.ndarray:
    arr = _config_array(value, name)
    if np.any(arr <= 0):
        raise ConfigError(f"{name} must be > 0, got {value!r}")
    return arr


def _range(value: Sequence[float], name: str, lower: float = 0.0,
           upper: float = np.inf, strict: bool = True) -> tuple[float, float]:
    """A (lo, hi) pair with lower < lo <= hi < upper (or <= when not strict)."""
    arr = _config_array(value, name)
    if arr.shape != (2,) or arr[0] > arr[1]:
        raise ConfigError(f"{name} must be a (low, high) pair with low <= high, got {value!r}")
    lo, hi = float(arr[0]), float(arr[1])
    ok = (lo > lower and hi < upper) if strict else (lo >= lower and hi <= upper)
    if not ok:
        raise ConfigError(f"{name} must lie in ({lower}, {upper}), got {value!r}")
    return lo, hi


def _batch_size(n: object) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ConfigError(f"n (number of formations) must be an integer >= 1, got {n!r}")
    return int(n)


def _seeds(seeds: object, n: int | None) -> np.ndarray:
    """(N,) uint64 formation seeds: an array, or a scalar s giving s, s+1, ..., s+n-1."""
    arr = np.asarray(seeds)
    if arr.dtype.kind not in "iu" or arr.ndim > 1:
        raise ConfigError(f"seeds must be a non-negative integer or 1-D integer array, "
                          f"got {seeds!r}")
    if np.any(arr < 0):
        raise ConfigError(f"seeds must be non-negative, got min {int(arr.min())}")
    if arr.ndim == 0:
        count = 1 if n is None else _batch_size(n)
        return arr.astype(np.uint64) + np.arange(count, dtype=np.uint64)
    if arr.size == 0:
        raise ConfigError("seeds must not be empty")
    if n is not None and _batch_size(n) != arr.size:
        raise ConfigError(f"n={n} disagrees with len(seeds)={arr.size}")
    return arr.astype(np.uint64)


def _episodes(episode: object, n: int) -> np.ndarray:
    arr = np.asarray(episode)
    if arr.dtype.kind not in "iu" or np.any(arr < 0) or arr.shape not in ((), (n,)):
        raise ConfigError(f"episode must be a non-negative integer or ({n},) integer array, "
                          f"got {episode!r}")
    return np.broadcast_to(arr.astype(np.uint64), (n,))


# --------------------------------------------------------------------------------------
# centroid path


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
        from formation_env._planning_kernel import path_batch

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
        from formation_env._planning_kernel import pose_batch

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


# --------------------------------------------------------------------------------------
# shape schedule


@dataclass(frozen=True, eq=False)
class ShapeSchedule:
    """Piecewise-constant desired shape S_Fd = [pF (m), qF (m), betaF (rad)] per formation.

    Attributes (N formations, M switches):
        times: (N, M) switch times [s], strictly increasing; ``+inf`` entries (trailing)
            mean "no further switch" and let formations with fewer switches share a batch.
        shapes: (N, M + 1, 3) shape held before the first switch, between switches, and
            after the last one. Every shape must be a triangle: pF, qF > 0, 0 < betaF < pi.
        transition: (N,) (a scalar broadcasts) [s]. 0: a step at each switch time,
            right-continuous (the new shape holds from t = t_j on) with zero derivative, as
            the paper. > 0: a quintic smoothstep (C2) of that duration centred on t_j, so
            S = S_0 + sum_j (S_{j+1} - S_j) s((t - t_j) / T + 1/2); consecutive switches
            must then be >= T apart, so S(t) is always a convex combination of two
            consecutive (feasible) shapes and therefore feasible.
    """

    times: np.ndarray
    shapes: np.ndarray
    transition: np.ndarray | float = 0.0

    def __post_init__(self) -> None:
        times = np.array(self.times, dtype=np.float64)
        if times.ndim != 2:
            raise ConfigError(f"shape switch times must have shape (N, M), got {times.shape}")
        if np.any(np.isnan(times) | (times == -np.inf)):
            raise ConfigError("shape switch times contain NaN or -inf")
        n, m = times.shape
        if n < 1:
            raise ConfigError("shape schedule needs at least one formation")
        shapes = _config_array(self.shapes, "shapes")
        _check_shape(shapes, (n, m + 1, 3), "shapes")
        transition = _config_array(self.transition, "shape transition")
        if transition.shape not in ((), (n,)):
            raise ConfigError(f"shape transition must be a scalar or ({n},), got {transition.shape}")
        transition = np.broadcast_to(transition, (n,)).copy()
        if np.any(transition < 0):
            raise ConfigError(f"shape transition must be >= 0 s, got min {transition.min()!r}")
        gaps = np.diff(times, axis=1)  # inf - inf = nan: padding, fine
        with np.errstate(invalid="ignore"):
            bad = (gaps <= 0) | (gaps < transition[:, None])
        if np.any(bad):
            k, j = (int(i) for i in np.argwhere(bad)[0])
            raise ConfigError(
                f"shape switch times of formation {k} must increase by at least the transition "
                f"({transition[k]} s), +inf only trailing; got t[{j}] = {times[k, j]}, "
                f"t[{j + 1}] = {times[k, j + 1]}"
            )
        q = np.zeros(shapes.shape[:-1] + (6,))
        q[..., 3:] = shapes
        infeasible = infeasible_shape_mask(q)
        if np.any(infeasible):
            k, j = (int(i) for i in np.argwhere(infeasible)[0])
            raise DegenerateFormationError(
                f"desired shape {j} of formation {k} is not a triangle: [pF, qF, betaF] = "
                f"{shapes[k, j].tolist()} (need pF, qF > 0 m and 0 < betaF < pi rad); "
                f"{int(infeasible.sum())} infeasible shape(s) in total"
            )
        object.__setattr__(self, "times", _frozen(times))
        object.__setattr__(self, "shapes", _frozen(shapes))
        object.__setattr__(self, "transition", _frozen(transition))

    @classmethod
    def tile(cls, times: Sequence[float], shapes: Sequence[Sequence[float]], n: int = 1,
             transition: float = 0.0) -> ShapeSchedule:
        """The same schedule for n formations, from (M,) times and (M + 1, 3) shapes."""
        n = _batch_size(n)
        times_arr = np.asarray(times, dtype=np.float64).reshape(1, -1)
        shapes_arr = np.asarray(shapes, dtype=np.float64)
        if shapes_arr.ndim != 2:
            raise ConfigError(f"shapes must have shape (M + 1, 3), got {shapes_arr.shape}")
        return cls(np.repeat(times_arr, n, axis=0), np.repeat(shapes_arr[None], n, axis=0),
                   transition)

    @classmethod
    def constant(cls, shape: Sequence[float], n: int = 1) -> ShapeSchedule:
        """A fixed shape [pF, qF, betaF] for n formations."""
        return cls.tile([], [shape], n)

    @property
    def num_formations(self) -> int:
        return self.times.shape[0]

    @property
    def num_switches(self) -> int:
        return self.times.shape[1]

    def __call__(self, t: object) -> tuple[np.ndarray, np.ndarray]:
        """Desired shape S_Fd (N, 3) and its analytic rate (N, 3) at times t (N,) [s]."""
        return self._evaluate(_times(t, self.num_formations))

    def _evaluate(self, t: np.ndarray, q: np.ndarray | None = None,
                  rate: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Into columns 3:6 of q, rate (N, 6) if given."""
        from formation_env._planning_kernel import shape_batch

        q6 = np.empty((t.shape[0], 6)) if q is None else q
        rate6 = np.empty((t.shape[0], 6)) if rate is None else rate
        shape_batch(*self._arrays(), t, q6, rate6)
        return q6[:, 3:], rate6[:, 3:]

    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(times, shapes, transition): the compiled kernels' input."""
        return self.times, self.shapes, self.transition

    def select(self, indices: object) -> ShapeSchedule:
        idx = np.asarray(indices)
        return ShapeSchedule._trusted(self.times[idx], self.shapes[idx], self.transition[idx])

    def padded(self, switches: int) -> ShapeSchedule:
        """The same schedule with ``+inf`` switches (repeating the last shape) up to M."""
        extra = switches - self.num_switches
        if extra <= 0:
            return self
        n = self.num_formations
        times = np.concatenate([self.times, np.full((n, extra), np.inf)], axis=1)
        last = np.repeat(self.shapes[:, -1:], extra, axis=1)
        return ShapeSchedule._trusted(times, np.concatenate([self.shapes, last], axis=1),
                                      self.transition)

    @classmethod
    def _trusted(cls, times: np.ndarray, shapes: np.ndarray,
                 transition: np.ndarray) -> ShapeSchedule:
        obj = object.__new__(cls)
        for name, arr in (("times", times), ("shapes", shapes), ("transition", transition)):
            object.__setattr__(obj, name, _frozen(np.ascontiguousarray(arr, dtype=np.float64)))
        return obj


def paper_schedule(n: int = 1, transition: float = 0.0) -> ShapeSchedule:
    """Section V's shape: [1, 1, pi/3], [0.75 m, 1.5 m, pi/6] for 14 s < t < 46 s, then back.

    With steps the schedule is right-continuous, so the middle shape holds on [14, 46) s
    (the paper's open interval differs only at t = 14 s exactly). With ``transition`` > 0
    each switch is a quintic smoothstep of that duration [s] centred on 14 s and 46 s.
    """
    return ShapeSchedule.tile(PAPER_SWITCH_TIMES, PAPER_SHAPES, n, transition)


# --------------------------------------------------------------------------------------
# plan


@dataclass(frozen=True, eq=False)
class FormationPlan:
    """Off-line plan for N formations: centroid path + shape schedule, or a table.

    Attributes:
        path: centroid path (gives xFd, yFd, psiFd).
        shape: shape schedule (gives pFd, qFd, betaFd).
        family: (N,) labels of the path family of each formation (informational).
        tables: None (every formation analytic), or (N,) object array holding, per
            formation, a :class:`TrajectoryTable` it follows instead of its path and shape
            (whose rows are then placeholders: see :meth:`from_table`), or None.
    """

    path: SinusoidPath
    shape: ShapeSchedule
    family: np.ndarray = field(default=None)  # type: ignore[assignment]
    tables: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.path, SinusoidPath) or not isinstance(self.shape, ShapeSchedule):
            raise ConfigError("FormationPlan needs a SinusoidPath and a ShapeSchedule")
        n = self.path.num_formations
        if self.shape.num_formations != n:
            raise ConfigError(f"path has {n} formations but the shape schedule has "
                              f"{self.shape.num_formations}")
        family = np.full(n, "custom") if self.family is None else np.asarray(self.family, str)
        if family.shape != (n,):
            raise ConfigError(f"family must have shape ({n},), got {family.shape}")
        object.__setattr__(self, "family", _frozen(family.copy()))
        if self.tables is not None:
            tables = np.empty(n, dtype=object)
            try:
                tables[:] = list(self.tables)
            except (TypeError, ValueError):
                raise ConfigError(f"tables must be a sequence of {n} TrajectoryTable or None") from None
            if not all(tb is None or isinstance(tb, TrajectoryTable) for tb in tables):
                raise ConfigError("tables must hold TrajectoryTable or None entries")
            # no table at all: the analytic plan, so its fast paths stay as they were
            object.__setattr__(self, "tables", None if all(tb is None for tb in tables) else
                               _frozen(tables))

    @classmethod
    def from_table(cls, table: TrajectoryTable, n: int = 1) -> FormationPlan:
        """n formations following ``table``. Their path and shape rows are placeholders
        (a unit-speed line along the first row's heading, its shape held) that nothing
        evaluates: the table gives q_des (see :meth:`__call__`)."""
        if not isinstance(table, TrajectoryTable):
            raise ConfigError(f"from_table needs a TrajectoryTable, got {type(table).__name__}")
        n = _batch_size(n)
        q0 = table.values[0, :6]
        path = SinusoidPath._trusted(
            offset=np.tile(q0[:2], (n, 1)), velocity=np.tile([np.sin(q0[2]), np.cos(q0[2])], (n, 1)),
            amplitude=np.zeros((n, 2, 0)), frequency=np.zeros((n, 2, 0)), phase=np.zeros((n, 2, 0)))
        shape = ShapeSchedule._trusted(np.zeros((n, 0)), np.tile(q0[3:], (n, 1, 1)), np.zeros(n))
        return cls(path, shape, np.full(n, table.name), np.full(n, table, dtype=object))

    @property
    def num_formations(self) -> int:
        return self.path.num_formations

    @property
    def tabulated(self) -> np.ndarray:
        """(N,) bool: formations that follow a :class:`TrajectoryTable`."""
        if self.tables is None:
            return np.zeros(self.num_formations, dtype=bool)
        return np.array([tb is not None for tb in self.tables])

    def __len__(self) -> int:
        return self.num_formations

    def __call__(self, t: object) -> tuple[np.ndarray, np.ndarray]:
        """q_des(t) and q_des_dot(t), each (N, 6) = [xF, yF, psiF, pF, qF, betaF] (eq. 6).

        Args:
            t: (N,) per-formation times or a scalar for all [s]; finite. A plan of one
                formation also takes a 1-D array of M times and returns (M, 6) (the plan
                along a time grid; so a one-formation plan is a trajectory function for
                :func:`tabulate`).
        Returns:
            q_des [m, m, rad, m, m, rad] and its rate [per s]: analytic for the path and
            shape schedule (psiF wrapped to [-pi, pi)), or read from the formation's
            :class:`TrajectoryTable` (see :meth:`TrajectoryTable.__call__`).
        Raises:
            InputError: t is not finite or has the wrong shape.
            ConfigError: a centroid path stops at t (heading undefined).
        """
        n = self.num_formations
        if n == 1 and np.ndim(t) == 1 and np.size(t) > 1:
            return self.select(np.zeros(np.size(t), dtype=np.intp))(t)
        t = _times(t, n)
        q, rate = np.empty((t.shape[0], 6)), np.empty((t.shape[0], 6))
        self.path._pose(t, q, rate)
        self.shape._evaluate(t, q, rate)
        if self.tables is not None:
            from formation_env._planning_kernel import table_batch

            stack, index, dt = self._table_arrays
            table_batch(stack, index, _grid_coordinate(t, dt), q, rate)
        return q, rate

    @cached_property
    def _table_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(tables (U, R, 12), index (N, 2) int64, dt (N,)) for the compiled kernels: the
        distinct tables stacked (R = the most rows; shorter ones padded with their last
        row), and per formation [its table's slot (-1: analytic), that table's K];
        zero-size tables when no formation is tabulated."""
        n = self.num_formations
        index = np.zeros((n, 2), dtype=np.int64)
        index[:, 0] = -1
        dt = np.ones(n)
        unique: dict[int, int] = {}
        owners: list[TrajectoryTable] = []
        for k, tb in enumerate(() if self.tables is None else self.tables):
            if tb is not None:
                index[k] = unique.setdefault(id(tb), len(owners)), tb.num_steps
                if index[k, 0] == len(owners):
                    owners.append(tb)
                dt[k] = tb.dt
        stack = np.empty((len(owners), max((tb.values.shape[0] for tb in owners), default=1), 12))
        for j, tb in enumerate(owners):
            _put_table(stack, j, tb)
        return stack, index, dt

    def require_grid(self, dt: float) -> None:
        """ConfigError unless every table of the plan is on the grid of step ``dt`` [s] (the
        env reads row k at step k, so a table of another step would run at the wrong speed)."""
        for tb in () if self.tables is None else self.tables:
            if tb is not None and tb.dt != dt:
                raise ConfigError(f"trajectory {tb.name!r} is tabulated at dt = {tb.dt:g} s but the env "
                                  f"steps at dt = {dt:g} s; tabulate it at the env's dt")

    def select(self, indices: object) -> FormationPlan:
        """Sub-batch (or reordering / repetition) of formations by integer or bool index."""
        idx = np.asarray(indices)
        if idx.dtype.kind not in "iub" or idx.ndim != 1:
            raise ConfigError(f"indices must be a 1-D integer or boolean array, got {indices!r}")
        if idx.dtype.kind == "b" and idx.shape != (self.num_formations,):
            raise ConfigError(f"boolean indices must have shape ({self.num_formations},)")
        try:
            family = self.family[idx]
        except IndexError as exc:
            raise ConfigError(f"bad formation indices: {exc}") from None
        if family.size == 0:
            raise ConfigError("selection is empty")
        tables = None if self.tables is None else self.tables[idx]
        return FormationPlan(self.path.select(idx), self.shape.select(idx), family, tables)

    @classmethod
    def concatenate(cls, plans: Sequence[FormationPlan]) -> FormationPlan:
        """Stack plans into one batch (fewer path terms / switches are padded)."""
        plans = list(plans)
        if not plans or not all(isinstance(p, FormationPlan) for p in plans):
            raise ConfigError("concatenate needs a non-empty sequence of FormationPlan")
        terms = max(p.path.num_terms for p in plans)
        switches = max(p.shape.num_switches for p in plans)
        paths = [p.path.padded(terms) for p in plans]
        scheds = [p.shape.padded(switches) for p in plans]
        path = SinusoidPath._trusted(
            **{k: np.concatenate([getattr(p, k) for p in paths]) for k in _PATH_FIELDS})
        shape = ShapeSchedule._trusted(*(np.concatenate([getattr(s, k) for s in scheds])
                                         for k in ("times", "shapes", "transition")))
        tables = None
        if any(p.tables is not None for p in plans):
            tables = np.concatenate([np.full(p.num_formations, None, dtype=object) if p.tables is None
                                     else p.tables for p in plans])
        return cls(path, shape, np.concatenate([p.family for p in plans]), tables)

    def replace(self, indices: object, other: FormationPlan) -> FormationPlan:
        """A copy whose formations ``indices`` (integer, 1-D) come from ``other`` in order.

        Typical use: re-plan the formations of a vectorised env that reset.
        """
        idx = np.asarray(indices)
        if idx.dtype.kind not in "iu" or idx.ndim != 1 or idx.size != other.num_formations:
            raise ConfigError(f"indices must be 1-D integers, one per formation of other "
                              f"({other.num_formations}), got {indices!r}")
        if np.unique(idx).size != idx.size or np.any(idx < -self.num_formations) or np.any(
                idx >= self.num_formations):
            raise ConfigError("indices must be distinct and within the batch")
        both = FormationPlan.concatenate([self, other])
        order = np.arange(self.num_formations)
        order[idx] = self.num_formations + np.arange(idx.size)
        return both.select(order)


def _put_table(stack: np.ndarray, j: int, tb: TrajectoryTable) -> None:
    """Slot j of a (U, R, 12) table array now holds ``tb`` (padded with its last row)."""
    k = tb.values.shape[0]
    stack[j, :k] = tb.values
    stack[j, k:] = tb.values[-1]


class PlanTable:
    """A batch of plans held in writable arrays, re-planned in place formation by formation.

    What a vectorised env needs when a few of its N formations reset each step:
    :meth:`FormationPlan.replace` builds a new N-formation plan (O(N) copies, ~1 ms at
    N = 4096), :meth:`write` overwrites the rows. :attr:`plan` is the equivalent
    (immutable) FormationPlan. :attr:`arrays` is the env step's ``plan`` argument, eight
    arrays (numba unboxes each argument array at every call, ~85 ns): path offset (N, 2),
    velocity (N, 2), terms (3, N, 2, K) = amplitude, frequency, phase; shape times (N, M),
    shapes (N, M + 1, 3), transition (N,); tables (U, R, 12) and index (N, 2) int64 =
    [slot of the formation's table (-1: analytic), that table's K].

    Tabulated formations may mix with analytic ones. Each distinct :class:`TrajectoryTable`
    (by identity: every formation of a trajectory scenario shares one) is stored once, in
    a slot of the tables array; a slot no formation uses any more is reused by the next
    new table, so re-planning with fresh tables does not grow the array without bound.
    With no tabulated formation left the tables are zero-size again (U = 0).
    """

    def __init__(self, plan: FormationPlan) -> None:
        self._set(plan)

    def _set(self, plan: FormationPlan) -> None:
        stack, index, _ = plan._table_arrays
        path = plan.path
        self.arrays = (np.array(path.offset), np.array(path.velocity),
                       np.stack([path.amplitude, path.frequency, path.phase]),
                       *(np.array(a) for a in plan.shape._arrays()), stack.copy(), index.copy())
        self._owners: list[TrajectoryTable | None] = [None] * stack.shape[0]  # the table in each slot
        for k, j in enumerate(index[:, 0]):
            if j >= 0:
                self._owners[j] = plan.tables[k]
        self.family = plan.family.astype(object)  # names of any length
        self._plan: FormationPlan | None = plan

    @property
    def num_formations(self) -> int:
        return self.arrays[0].shape[0]

    @property
    def table_slots(self) -> int:
        """U: trajectory tables the arrays have room for (0: no formation is tabulated)."""
        return self.arrays[6].shape[0]

    def write(self, indices: np.ndarray, other: FormationPlan) -> None:
        """Formations ``indices`` (distinct ints) now follow ``other`` (one per index)."""
        idx = np.asarray(indices)
        if idx.shape != (other.num_formations,):
            raise ConfigError(f"need one index per formation of other ({other.num_formations}), "
                              f"got shape {idx.shape}")
        terms, switches = self.arrays[2].shape[3], self.arrays[3].shape[1]
        if other.path.num_terms > terms or other.shape.num_switches > switches:  # rare: grow
            self._set(FormationPlan.concatenate([self.plan, other]).select(np.arange(self.num_formations)))
            terms, switches = self.arrays[2].shape[3], self.arrays[3].shape[1]
        path, shape = other.path.padded(terms), other.shape.padded(switches)
        offset, velocity, path_terms, times, shapes, transition = self.arrays[:6]
        offset[idx], velocity[idx] = path.offset, path.velocity
        path_terms[:, idx] = np.stack([path.amplitude, path.frequency, path.phase])
        times[idx], shapes[idx], transition[idx] = shape._arrays()
        self._write_tables(idx, other)
        self.family[idx] = other.family
        self._plan = None

    def _write_tables(self, idx: np.ndarray, other: FormationPlan) -> None:
        """Point formations ``idx`` at the slots of ``other``'s tables (storing new ones)."""
        index = self.arrays[7]
        index[idx] = (-1, 0)
        if other.tables is None and not self._owners:  # analytic into analytic: nothing to do
            return
        slot = index[:, 0]
        in_use = np.zeros(len(self._owners), dtype=bool)
        in_use[slot[slot >= 0]] = True
        for j in np.flatnonzero(~in_use):  # free: no formation reads them any more
            self._owners[j] = None
        where = {id(tb): j for j, tb in enumerate(self._owners) if tb is not None}
        for k, tb in enumerate(() if other.tables is None else other.tables):
            if tb is not None:
                j = where.get(id(tb))
                if j is None:
                    j = where[id(tb)] = self._store(tb)
                index[idx[k]] = j, tb.num_steps
        if not any(tb is not None for tb in self._owners):  # all analytic again: zero-size
            self.arrays = (*self.arrays[:6], np.zeros((0, 1, 12)), index)
            self._owners = []

    def _store(self, tb: TrajectoryTable) -> int:
        """A free slot (after growing the tables if there is none) now holding ``tb``."""
        free = next((j for j, owner in enumerate(self._owners) if owner is None), None)
        width = self.arrays[6].shape[1]
        if free is None or tb.values.shape[0] > width:
            size = len(self._owners) if free is not None else max(1, 2 * len(self._owners))
            self._grow(size, max(tb.values.shape[0], width))
            free = next(j for j, owner in enumerate(self._owners) if owner is None)
        _put_table(self.arrays[6], free, tb)
        self._owners[free] = tb
        return free

    def _grow(self, size: int, rows: int) -> None:
        """Room for ``size`` tables of up to ``rows`` rows (the stored ones kept)."""
        stack = self.arrays[6]
        used, width = stack.shape[:2]
        grown = np.zeros((size, rows, 12))
        grown[:used, :width] = stack
        grown[:used, width:] = stack[:, -1:]  # a table is padded with its last row
        self._owners += [None] * (size - used)
        self.arrays = (*self.arrays[:6], grown, self.arrays[7])

    @property
    def plan(self) -> FormationPlan:
        """The table as a FormationPlan (a snapshot, rebuilt after each write)."""
        if self._plan is None:
            offset, velocity, terms, times, shapes, transition = (a.copy() for a in self.arrays[:6])
            path = SinusoidPath._trusted(offset=offset, velocity=velocity, amplitude=terms[0],
                                         frequency=terms[1], phase=terms[2])
            tables = None
            if self._owners:
                tables = np.array([None if j < 0 else self._owners[j] for j in self.arrays[7][:, 0]],
                                  dtype=object)
            self._plan = FormationPlan(path, ShapeSchedule._trusted(times, shapes, transition),
                                       self.family, tables)
        return self._plan


# --------------------------------------------------------------------------------------
# tabulated trajectories (user-defined tasks)

#: Grid coordinates t / dt within this many steps of an integer read that row exactly.
GRID_SNAP = 1e-6

_Q_NAMES = ("xF", "yF", "psiF", "pF", "qF", "betaF")


def _grid_coordinate(t: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """u = t / dt, snapped to the nearest integer within GRID_SNAP (so k * dt reads row k
    exactly, whatever the rounding of the product and the quotient)."""
    u = t / dt
    r = np.rint(u)
    return np.where(np.abs(u - r) <= GRID_SNAP, r, u)


@dataclass(frozen=True, eq=False)
class TrajectoryTable:
    """One desired formation trajectory tabulated on the control grid t_k = k dt, k = 0..K.

    Attributes:
        values: (K + 1, 12), K >= 1: row k is [q_des(t_k), q_des_dot(t_k)], q_des = [xF (m),
            yF (m), psiF (rad, eq. 3's: from +y, clockwise), pF (m), qF (m), betaF (rad)]
            and its rate [m/s, rad/s]. psiF is kept as given (the control layer wraps the
            heading error, eq. 6), so wrapped or continuous headings both work.
        dt: grid step [s]: the env's control period Ts.
        name: label (error messages, :attr:`FormationPlan.family`).

    Every value must be finite and every shape a triangle (pF, qF > 0, 0 < betaF < pi):
    ConfigError naming the first bad time otherwise. Build one with :func:`tabulate`.
    """

    values: np.ndarray
    dt: float
    name: str = "custom"

    def __post_init__(self) -> None:
        name = self.name if isinstance(self.name, str) and self.name else "custom"
        object.__setattr__(self, "name", name)
        dt = config_real(self.dt, f"trajectory {name!r}: dt", low=0.0, strict=True)
        object.__setattr__(self, "dt", dt)
        try:
            values = np.array(self.values, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"trajectory {name!r}: values must be numeric ({exc})") from None
        if values.ndim != 2 or values.shape[1] != 12 or values.shape[0] < 2:
            raise ConfigError(f"trajectory {name!r}: values must have shape (K + 1, 12) with K >= 1, "
                              f"got {values.shape}")
        bad = ~np.isfinite(values)
        if bad.any():
            k, c = (int(i) for i in np.argwhere(bad)[0])
            what = f"q_des {_Q_NAMES[c]}" if c < 6 else f"q_des_dot {_Q_NAMES[c - 6]}"
            raise ConfigError(f"trajectory {name!r}: {what} is {values[k, c]} at t = {k * dt:.6g} s "
                              f"(row {k}); every value must be finite")
        infeasible = infeasible_shape_mask(values[:, :6])
        if infeasible.any():
            k = int(np.argmax(infeasible))
            raise ConfigError(f"trajectory {name!r}: the desired shape at t = {k * dt:.6g} s (row {k}) "
                              f"is not a triangle: [pF, qF, betaF] = {values[k, 3:6].tolist()} "
                              "(need pF, qF > 0 m and 0 < betaF < pi rad)")
        object.__setattr__(self, "values", _frozen(values))

    @property
    def num_steps(self) -> int:
        """K: the table holds t_0 = 0 .. t_K = K dt."""
        return self.values.shape[0] - 1

    @property
    def duration(self) -> float:
        """K dt [s]."""
        return self.num_steps * self.dt

    def __call__(self, t: object) -> tuple[np.ndarray, np.ndarray]:
        """q_des, q_des_dot (M, 6) at M times t [s] (a scalar gives M = 1).

        At grid times t = k dt (within GRID_SNAP steps) row k exactly; between grid times
        linear interpolation of q_des (psiF along the wrapped difference) and, separately,
        of q_des_dot; before 0 and after K dt the end rows hold with zero rate.
        """
        return FormationPlan.from_table(self)(np.atleast_1d(np.asarray(t, dtype=np.float64)))


def tabulate(fn: Callable[[np.ndarray], tuple[Any, Any]], duration: float, dt: float = 0.1,
             name: str = "custom") -> FormationPlan:
    """A user-defined desired trajectory as a one-formation plan the compiled env step runs.

    ``fn(t) -> (q_des, q_des_dot)`` is called once, with the 1-D array of grid times
    t_k = k dt, k = 0..K, K = max(1, round(duration / dt)) (the env's default episode
    length, ``max_cycles``), and must return two (K + 1, 6) arrays: q_des = [xF, yF, psiF,
    pF, qF, betaF] in the conventions of :mod:`formation_env.geometry` (psiF from +y,
    clockwise; a heading along the path is psiFd = pi/2 - atan2(dy, dx), Section V) and its
    time derivative, which the control layer feeds forward (eq. 6). The env's q_des at step
    k is then row k, i.e. fn(t)[k] bit for bit; after K dt the last row holds with zero rate.

    Args:
        fn: the trajectory (numpy-vectorised); a one-formation :class:`FormationPlan` or a
            :class:`WaypointTrajectory` qualifies.
        duration: [s] > 0.
        dt: grid step [s] (the env's Ts; default 0.1).
        name: label for errors and :attr:`FormationPlan.family`.
    Raises:
        ConfigError (one line, naming the problem and the first bad time): fn does not
        return two arrays of shape (K + 1, 6), or a value is NaN/inf, or a shape is not a
        triangle (pF, qF > 0, 0 < betaF < pi). Exceptions fn raises propagate.
    """
    if not callable(fn):
        raise ConfigError(f"trajectory {name!r}: fn must be callable, got {type(fn).__name__}")
    duration = config_real(duration, f"trajectory {name!r}: duration", low=0.0, strict=True)
    dt = config_real(dt, f"trajectory {name!r}: dt", low=0.0, strict=True)
    k = max(1, int(round(duration / dt)))
    t = np.arange(k + 1) * dt  # = steps * dt in the env step, bit for bit
    out = fn(t)
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise ConfigError(f"trajectory {name!r}: fn(t) must return (q_des, q_des_dot), got "
                          f"{type(out).__name__}")
    parts = []
    for label, value in zip(("q_des", "q_des_dot"), out, strict=True):
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"trajectory {name!r}: {label} must be numeric ({exc})") from None
        if arr.shape != (k + 1, 6):
            raise ConfigError(f"trajectory {name!r}: {label} must have shape ({k + 1}, 6) (one row per "
                              f"time of t, shape ({k + 1},)), got {arr.shape}")
        parts.append(arr)
    return FormationPlan.from_table(TrajectoryTable(np.concatenate(parts, axis=1), dt, name))


@dataclass(frozen=True, eq=False)
class WaypointTrajectory:
    """A trajectory through waypoints: ``fn(t) -> (q_des, q_des_dot)`` for :func:`tabulate`.

    Centroid: the cubic Hermite spline through (times[k], points[k]) [s, m] with velocities
    ``velocities[k]`` [m/s] (C1: position and velocity continuous; outside [times[0],
    times[-1]] a straight line at the end velocity, or periodic when ``period`` is set).
    Heading along its velocity, psiFd = atan2(x', y') (= pi/2 - atan2(y', x'), Section V),
    rate -(x' y'' - y' x'') / |c'|^2 (continuous in psiFd, its rate may jump at a waypoint,
    where the spline's acceleration does). Shape [pF, qF, betaF]: shapes[j] at
    shape_times[j], a quintic smoothstep from each keyframe to the next (C2, zero rate at
    the keyframes; repeat a shape to hold it), the end keyframes held outside. Every rate
    is analytic. Build one with :func:`waypoint_trajectory`.
    """

    times: np.ndarray
    points: np.ndarray
    velocities: np.ndarray
    shape_times: np.ndarray
    shapes: np.ndarray
    period: float | None = None

    @property
    def duration(self) -> float:
        """times[-1] [s] (the default episode length of :meth:`Scenario.from_trajectory`)."""
        return float(self.times[-1])

    def __call__(self, t: object) -> tuple[np.ndarray, np.ndarray]:
        """q_des, q_des_dot: (6,) each for a scalar t [s], (M, 6) for a 1-D array of M times.

        Raises:
            ConfigError: the path speed vanishes at a requested time (heading undefined).
        """
        from formation_env._planning_kernel import waypoint_batch

        arr = as_finite_array(t, "t (time)")
        if arr.ndim > 1:
            raise InputError(f"t (time) must be a scalar or 1-D, got shape {arr.shape}")
        flat = np.atleast_1d(arr)
        if self.period is not None:  # a closed loop repeats
            flat = self.times[0] + np.mod(flat - self.times[0], self.period)
        q, rate = np.empty((flat.size, 6)), np.empty((flat.size, 6))
        bad = waypoint_batch(self.times, self.points, self.velocities, self.shape_times, self.shapes,
                             flat, q, rate)
        if bad >= 0:
            raise ConfigError(f"waypoint path stops at t = {np.atleast_1d(arr)[bad]:.6g} s (speed "
                              f"{np.hypot(*rate[bad, :2]):.3g} m/s < {MIN_PATH_SPEED} m/s): the heading "
                              "psiFd is undefined there; move the waypoints or give velocities")
        return (q[0], rate[0]) if arr.ndim == 0 else (q, rate)


def waypoint_trajectory(times: Sequence[float], points: Sequence[Sequence[float]], *,
                        velocities: Sequence[Sequence[float]] | None = None, closed: bool = False,
                        shape_times: Sequence[float] | None = None,
                        shapes: Sequence[Sequence[float]] | None = None) -> WaypointTrajectory:
    """The C1 spline through centroid waypoints, heading along the path, keyframed shapes.

    Args:
        times: (K,) strictly increasing waypoint times [s], K >= 2 (the env starts at t = 0,
            so usually times[0] = 0).
        points: (K, 2) centroid waypoints [xF, yF] [m].
        velocities: (K, 2) centroid velocities at the waypoints [m/s]; default Catmull-Rom
            (non-uniform): (p[k+1] - p[k-1]) / (t[k+1] - t[k-1]) inside, one-sided chords
            at the ends, or the chord across the seam when ``closed``.
        closed: the last point must equal the first; the loop is periodic in t with period
            times[-1] - times[0] (C1 across the seam).
        shape_times: (M,) strictly increasing shape keyframe times [s]; needed with M >= 2
            shapes.
        shapes: (M, 3) keyframe shapes [pF (m), qF (m), betaF (rad)], each a triangle
            (pF, qF > 0, 0 < betaF < pi; then every smoothstep blend is one too); default
            the paper's [1 m, 1 m, pi/3] throughout.
    Raises:
        ConfigError: bad shapes or orders of the arguments, NaN/inf, an open seam.
    """
    t = _config_array(times, "waypoint times")
    if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ConfigError(f"waypoint times must be a strictly increasing 1-D array of >= 2 times [s], "
                          f"got {t.tolist() if t.ndim == 1 else t.shape}")
    p = _config_array(points, "waypoint points")
    _check_shape(p, (t.size, 2), "waypoint points")
    if closed and not np.allclose(p[0], p[-1], rtol=0.0, atol=1e-9):
        raise ConfigError(f"closed: the last waypoint {p[-1].tolist()} must equal the first {p[0].tolist()}")
    if closed:
        p[-1] = p[0]  # exactly, so the loop repeats bit for bit
    if velocities is not None:
        v = _config_array(velocities, "waypoint velocities")
        _check_shape(v, (t.size, 2), "waypoint velocities")
    else:  # Catmull-Rom: the chord through the neighbours
        v = np.empty_like(p)
        v[1:-1] = (p[2:] - p[:-2]) / (t[2:] - t[:-2])[:, None]
        if closed and t.size > 2:
            v[0] = v[-1] = (p[1] - p[-2]) / ((t[1] - t[0]) + (t[-1] - t[-2]))
        else:
            v[0] = (p[1] - p[0]) / (t[1] - t[0])
            v[-1] = (p[-1] - p[-2]) / (t[-1] - t[-2])
    if shapes is None:
        s = np.array([PAPER_SHAPES[0]])
    else:
        s = _config_array(shapes, "shapes")
        if s.ndim != 2 or s.shape[1] != 3 or s.shape[0] < 1:
            raise ConfigError(f"shapes must have shape (M, 3) [pF, qF, betaF], got {s.shape}")
    if shape_times is None:
        if s.shape[0] > 1:
            raise ConfigError(f"{s.shape[0]} keyframe shapes need shape_times (one time each)")
        st = np.zeros(1)
    else:
        st = _config_array(shape_times, "shape_times")
        if st.shape != (s.shape[0],) or np.any(np.diff(st) <= 0):
            raise ConfigError(f"shape_times must be {s.shape[0]} strictly increasing times [s], got "
                              f"{st.tolist() if st.ndim == 1 else st.shape}")
    q = np.zeros((s.shape[0], 6))
    q[:, 3:] = s
    infeasible = infeasible_shape_mask(q)
    if infeasible.any():
        j = int(np.argmax(infeasible))
        raise ConfigError(f"keyframe shape {j} (t = {st[j]:.6g} s) is not a triangle: [pF, qF, betaF] = "
                          f"{s[j].tolist()} (need pF, qF > 0 m and 0 < betaF < pi rad)")
    return WaypointTrajectory(*(_frozen(a) for a in (t, p, v, st, s)),
                              period=float(t[-1] - t[0]) if closed else None)


# --------------------------------------------------------------------------------------
# factories


def _resolve_shape(shape: ShapeSchedule | None, n: int, transition: float) -> ShapeSchedule:
    if shape is None:
        return paper_schedule(n, transition)
    if not isinstance(shape, ShapeSchedule):
        raise ConfigError(f"shape must be a ShapeSchedule or None, got {type(shape).__name__}")
    if shape.num_formations == n:
        return shape
    if shape.num_formations == 1:
        return shape.select(np.zeros(n, dtype=np.intp))
    raise ConfigError(f"shape schedule has {shape.num_formations} formations, need 1 or {n}")


def _point(value: Sequence[float], name: str) -> np.ndarray:
    arr = _config_array(value, name)
    if arr.shape != (2,):
        raise ConfigError(f"{name} must be an (x, y) pair [m], got {value!r}")
    return arr


def _plan(n: int, offset: np.ndarray, velocity: np.ndarray, terms: list[tuple[Any, ...]],
          shape: ShapeSchedule, family: str) -> FormationPlan:
    """Plan with the same path for n formations; terms = [(ax, ay, w, phx, phy), ...]."""
    k = len(terms)
    amp, freq, phase = np.zeros((3, n, 2, k))
    for j, (ax, ay, w, phx, phy) in enumerate(terms):
        amp[:, :, j] = (ax, ay)
        freq[:, :, j] = w
        phase[:, :, j] = (phx, phy)
    path = SinusoidPath(np.tile(offset, (n, 1)), np.tile(velocity, (n, 1)), amp, freq, phase)
    return FormationPlan(path, shape, np.full(n, family))


def paper_plan(n: int = 1, transition: float = 0.0) -> FormationPlan:
    """Section V: x_Fd = 0.2 t, y_Fd = 4 cos(pi t / 30) [m], psi_Fd = pi/2 - atan2(y', x').

    The shape is [1 m, 1 m, pi/3], [0.75 m, 1.5 m, pi/6] for 14 s < t < 46 s, then back
    (:func:`paper_schedule`). Speed 0.2..0.46 m/s; |psi_Fd_dot| <= 0.22 rad/s.
    """
    n = _batch_size(n)
    # 4 cos(a) = 4 sin(a + pi/2): one y term, no x term.
    terms = [(0.0, 4.0, np.pi / 30.0, 0.0, np.pi / 2.0)]
    return _plan(n, np.zeros(2), np.array([0.2, 0.0]), terms,
                 paper_schedule(n, transition), "paper")


def circle_plan(n: int = 1, radius: float = 4.0, speed: float = 0.3,
                center: Sequence[float] = (0.0, 0.0), start_angle: float = -np.pi / 2,
                clockwise: bool = False, transition: float = 0.0,
                shape: ShapeSchedule | None = None) -> FormationPlan:
    """Circle ``c + radius (cos(wt + a0), sin(wt + a0))``, w = +-speed/radius.

    Args:
        radius [m] > 0; speed (constant) [m/s] > 0; center [m]; start_angle a0 [rad]
        (default: start at the bottom, moving towards +x when counter-clockwise);
        transition/shape: the shape schedule (default: the paper's, see paper_schedule).
    Defaults: 0.3 m/s, psi_Fd_dot = 0.075 rad/s (period 84 s).
    """
    n = _batch_size(n)
    radius = float(_positive(radius, "radius"))
    w = float(_positive(speed, "speed")) / radius * (-1.0 if clockwise else 1.0)
    a0 = float(_config_array(start_angle, "start_angle"))
    terms = [(radius, radius, w, a0 + np.pi / 2.0, a0)]
    return _plan(n, _point(center, "center"), np.zeros(2), terms,
                 _resolve_shape(shape, n, transition), "circle")


def lemniscate_plan(n: int = 1, width: float = 4.0, height: float = 2.0, speed: float = 0.35,
                    center: Sequence[float] = (0.0, 0.0), transition: float = 0.0,
                    shape: ShapeSchedule | None = None) -> FormationPlan:
    """Lemniscate of Gerono ``x = cx + A sin(wt)``, ``y = cy + B sin(2wt)``.

    Args:
        width A [m] > 0 (half extent in x), height B [m] > 0 (half extent in y);
        speed: the peak centroid speed [m/s] (reached at the crossing), so
        w = speed / sqrt(A^2 + 4 B^2). The speed never vanishes: where cos(wt) = 0,
        cos(2wt) = -1; for B = A/2 the minimum is 0.47 x the peak.
    Defaults: period 102 s, |psi_Fd_dot| <= 0.2 rad/s, min turn radius 0.83 m (the paper's
    path: 0.91 m).
    """
    n = _batch_size(n)
    a = float(_positive(width, "width"))
    b = float(_positive(height, "height"))
    w = float(_positive(speed, "speed")) / np.hypot(a, 2.0 * b)
    terms = [(a, 0.0, w, 0.0, 0.0), (0.0, b, 2.0 * w, 0.0, 0.0)]
    return _plan(n, _point(center, "center"), np.zeros(2), terms,
                 _resolve_shape(shape, n, transition), "lemniscate")


def line_plan(n: int = 1, speed: float = 0.3, heading: float = np.pi / 2,
              start: Sequence[float] = (0.0, 0.0), transition: float = 0.0,
              shape: ShapeSchedule | None = None) -> FormationPlan:
    """Straight line from ``start`` [m] at ``speed`` [m/s] > 0 along ``heading`` [rad].

    heading follows psiF's convention (clockwise from +y): the default pi/2 is +x.
    """
    n = _batch_size(n)
    speed = float(_positive(speed, "speed"))
    psi = float(_config_array(heading, "heading"))
    velocity = speed * np.array([np.sin(psi), np.cos(psi)])
    return _plan(n, _point(start, "start"), velocity, [],
                 _resolve_shape(shape, n, transition), "line")


# --------------------------------------------------------------------------------------
# random plans

#: rng "step" counter used for planning draws, so they never coincide with other
#: STREAM_RESET draws of the same (seed, episode) made at step 0.
_PLAN_STEP = 0x706C616E  # "plan"
_SMOOTH_TERMS = 3
_SMOOTH_SLOPE = 0.6  # max lateral speed / drift speed of the smooth family
_SMOOTH_FREQ = (0.03, 0.2)  # [rad/s]
_LEMNISCATE_RATIO = (0.3, 0.5)  # B / A
_LEMNISCATE_CURVATURE = 4.8  # max curvature x A over that ratio range (measured: 4.79)
# Lanes of the uniform draw; the path lanes come first and never move.
_L_FAMILY, _L_START, _L_ROT, _L_SPEED, _L_DIR, _L_PHASE = 0, 1, 3, 4, 5, 6
_L_RADIUS, _L_RATIO, _L_SIZE, _L_SCALE = 7, 8, 9, 10
_L_SMOOTH = 11  # 3 x _SMOOTH_TERMS lanes: frequency, weight, phase
_L_SCHEDULE = _L_SMOOTH + 3 * _SMOOTH_TERMS  # switch gaps, then shapes
#: A lower bound on every random family's speed / the low end of speed_range: circle and
#: line keep it, the smooth family >= 1 / sqrt(1 + 0.6^2) = 0.857, the lemniscate >= 0.4677
#: (measured over B / A in [0.3, 0.5]; the minimum is at 0.5).
_MIN_SPEED_FRACTION = 0.46


def random_plan(
    seeds: object,
    episode: object = 0,
    families: Sequence[str] = FAMILIES,
    *,
    n: int | None = None,
    speed_range: Sequence[float] = (0.1, 0.4),
    min_turn_radius: float = 1.5,
    start_box: float = 2.0,
    side_range: Sequence[float] = (0.6, 1.6),
    angle_range: Sequence[float] = (np.pi / 8, np.pi / 2),
    switch_gap: Sequence[float] = (8.0, 30.0),
    num_switches: int = 4,
    transition: float = 0.0,
) -> FormationPlan:
    """Per-formation random plans, reproducible per formation.

    Formation k's plan is a pure function of (seeds[k], episode[k]) and the keyword
    arguments: it does not depend on the batch size or on the other formations. Draws come
    from :func:`formation_env.rng.uniform` (stream STREAM_RESET, a planning-only step tag).

    Args:
        seeds: (N,) non-negative integer seeds, or one integer s meaning s, s+1, ..., s+n-1.
        episode: integer or (N,) episode counters.
        families: path families to draw from uniformly (subset of :data:`FAMILIES`).
        n: batch size when ``seeds`` is a scalar (default 1).
        speed_range: (lo, hi) peak centroid speed [m/s]. Circle and line keep that speed;
            the smooth family's speed stays within [0.85, 1] x peak, the lemniscate's
            within [0.46, 1] x peak. So the speed is always > 0.46 lo and <= hi.
        min_turn_radius: lower bound R on the path's radius of curvature [m] (> 0), so
            |psi_Fd_dot| <= hi / R. Circles have radius in [1, 3] x R; lemniscates
            A in [1, 1.5] x 4.8 x R (4.8 = max curvature x A for B / A in [0.3, 0.5]).
        start_box: the centroid starts uniformly in [-start_box, start_box]^2 [m].
        side_range: (lo, hi) pF and qF [m], lo > 0.
        angle_range: (lo, hi) betaF [rad], 0 < lo <= hi < pi.
        switch_gap: (lo, hi) time before the first switch and between switches [s];
            lo must be >= transition.
        num_switches: number of shape switches M >= 0 (shapes: M + 1 drawn in the ranges).
        transition: shape transition duration [s] (0: steps).

    Families: "circle" (radius, direction and start angle random), "lemniscate" (of
    Gerono, random size, ratio, phase and rotation), "line" (random direction), "smooth"
    (drift V along a random direction plus 3 lateral sinusoids, w in [0.03, 0.2] rad/s,
    lateral speed <= 0.6 V, lateral acceleration <= V^2 / min_turn_radius).

    Robot speeds: while the shape is constant the formation moves rigidly, so each robot's
    feed-forward speed ``|J^-1(q_des) q_des_dot|`` is at most hi (1 + d / R), d the largest
    vertex-centroid distance (1.19 m for sides <= 1.6 m, betaF <= pi/2): 0.72 m/s with the
    defaults, under the Pioneer's 0.75 m/s. A shape transition T > 0 adds the shape rate
    (up to 1.875 |dS| / T), so keep T large (>= 8 s) if the bound matters.
    """
    seeds_arr = _seeds(seeds, n)
    count = seeds_arr.size
    episodes = _episodes(episode, count)
    families = tuple(families)
    if not families or any(f not in FAMILIES for f in families):
        raise ConfigError(f"families must be a non-empty subset of {FAMILIES}, got {families!r}")
    v_lo, v_hi = _range(speed_range, "speed_range")
    r_min = float(_positive(min_turn_radius, "min_turn_radius"))
    box = float(_config_array(start_box, "start_box"))
    if box < 0:
        raise ConfigError(f"start_box must be >= 0 m, got {start_box!r}")
    s_lo, s_hi = _range(side_range, "side_range")
    b_lo, b_hi = _range(angle_range, "angle_range", 0.0, np.pi)
    g_lo, g_hi = _range(switch_gap, "switch_gap")
    if isinstance(num_switches, bool) or not isinstance(num_switches, (int, np.integer)) or (
            num_switches < 0):
        raise ConfigError(f"num_switches must be an integer >= 0, got {num_switches!r}")
    width = float(_config_array(transition, "transition"))
    if width < 0 or g_lo < width:
        raise ConfigError(f"transition must be in [0, switch_gap low = {g_lo}] s, got {width!r}")
    m = int(num_switches)

    from formation_env._planning_kernel import random_plan_rows

    u = uniform(seeds_arr, episodes, _PLAN_STEP, STREAM_RESET, _L_SCHEDULE + m + 3 * (m + 1))
    # the arithmetic per formation, compiled (the numpy form was ~60 small array operations)
    codes = np.array([FAMILIES.index(f) for f in families], dtype=np.int64)
    cst = np.array([v_lo, v_hi, r_min, box, s_lo, s_hi, b_lo, b_hi, g_lo, g_hi,
                    _SMOOTH_SLOPE, 1.0 + _SMOOTH_SLOPE**2, _SMOOTH_FREQ[0],
                    _SMOOTH_FREQ[1] - _SMOOTH_FREQ[0], _LEMNISCATE_RATIO[0],
                    _LEMNISCATE_RATIO[1] - _LEMNISCATE_RATIO[0], _LEMNISCATE_CURVATURE])
    family = np.empty(count, dtype=np.int64)
    offset, velocity = np.empty((count, 2)), np.zeros((count, 2))
    amp, freq, phase = np.zeros((3, count, 2, _SMOOTH_TERMS))
    times, shapes = np.empty((count, m)), np.empty((count, m + 1, 3))
    random_plan_rows(u, codes, cst, family, offset, velocity, amp, freq, phase, times, shapes)
    arrays = (offset, velocity, amp, freq, phase)
    if _MIN_SPEED_FRACTION * v_lo > MIN_PATH_SPEED and all(np.isfinite(a).all() for a in arrays):
        # every family keeps its speed >= 0.467 v_lo (see the docstring): certified by
        # construction, so SinusoidPath's own check (which samples each lemniscate, ~0.1 ms
        # for the ~36 plans an env of 4096 formations redraws per step) can only pass
        path = SinusoidPath._trusted(**dict(zip(_PATH_FIELDS, arrays, strict=True)))
    else:
        path = SinusoidPath(*arrays)
    schedule = ShapeSchedule(times, shapes, width)
    return FormationPlan(path, schedule, np.asarray(families)[family])


# --------------------------------------------------------------------------------------
# by name


def _check_kwargs(name: str, factory: Callable[..., FormationPlan], kwargs: dict[str, Any],
                  reserved: tuple[str, ...]) -> None:
    """ConfigError naming the keyword arguments ``factory`` does not accept."""
    accepted = set(inspect.signature(factory).parameters) - set(reserved)
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise ConfigError(f"plan {name!r} does not take {', '.join(unknown)}; it takes "
                          f"{', '.join(sorted(accepted))}")


def _deterministic(name: str, factory: Callable[..., FormationPlan]) -> Callable[..., Any]:
    def build(n: int, seeds: object, **kwargs: Any) -> FormationPlan:
        _check_kwargs(name, factory, kwargs, ("n",))
        if seeds is not None:
            count = np.asarray(seeds).size
            if n not in (1, count):
                raise ConfigError(f"n={n} disagrees with len(seeds)={count}")
            n = count
        return factory(n=n, **kwargs)
    return build


def _random(name: str, families: tuple[str, ...] | None) -> Callable[..., Any]:
    def build(n: int, seeds: object, **kwargs: Any) -> FormationPlan:
        reserved = ("seeds", "n") if families is None else ("seeds", "n", "families")
        _check_kwargs(name, random_plan, kwargs, reserved)
        if families is not None:
            kwargs["families"] = families
        if seeds is None:
            seeds = entropy_seed()
        scalar = np.asarray(seeds).ndim == 0
        return random_plan(seeds, n=n if scalar else None, **kwargs)
    return build


_BUILDERS: dict[str, Callable[..., FormationPlan]] = {
    "paper": _deterministic("paper", paper_plan),
    "circle": _deterministic("circle", circle_plan),
    "lemniscate": _deterministic("lemniscate", lemniscate_plan),
    "line": _deterministic("line", line_plan),
    "random": _random("random", None),
    **{f"random_{f}": _random(f"random_{f}", (f,)) for f in FAMILIES},
}
#: Names :func:`make_plan` knows.
PLAN_NAMES = tuple(_BUILDERS)


def make_plan(name: str, n: int = 1, seeds: object = None, **kwargs: Any) -> FormationPlan:
    """Build a plan by name: one of :data:`PLAN_NAMES`.

    Deterministic plans ("paper", "circle", "lemniscate", "line") take n formations (or
    len(seeds) if seeds is given) and the factory's keyword arguments. Random plans
    ("random", "random_<family>") take seeds (array, or a scalar with n), ``episode`` and
    :func:`random_plan`'s keywords; seeds=None draws a fresh seed from OS entropy.
    """
    try:
        builder = _BUILDERS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown plan {name!r}; known plans: {', '.join(PLAN_NAMES)}") from None
    return builder(_batch_size(n), seeds, **kwargs)
