"""User-defined trajectories: :func:`tabulate` any ``fn(t) -> (q_des, q_des_dot)``, and
:func:`waypoint_trajectory`, such an fn through centroid waypoints.

:func:`tabulate` samples fn on the control grid into a
:class:`~formation_env.planning.plans.TrajectoryTable` (a one-formation plan the env step
reads row by row). :class:`WaypointTrajectory` is a C1 cubic Hermite (Catmull-Rom) spline
through the waypoints, the heading along it, shapes keyframed with the quintic smoothstep,
every rate analytic.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from formation_env.errors import ConfigError, InputError
from formation_env.geometry import infeasible_shape_mask
from formation_env.planning._args import _check_shape, _config_array, _frozen
from formation_env.planning.constants import MIN_PATH_SPEED
from formation_env.planning.plans import FormationPlan, TrajectoryTable
from formation_env.planning.shapes import PAPER_SHAPES
from formation_env.validation import as_finite_array, config_real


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
        from formation_env.planning.kernels import waypoint_batch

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
