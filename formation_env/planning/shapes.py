"""Desired shape of the planning layer: :class:`ShapeSchedule` and the paper's (Section V).

Piecewise-constant ``[pF, qF, betaF]`` with switching times, as steps or C2 quintic
smoothsteps; :func:`paper_schedule` and the ``PAPER_*`` constants give Section V's run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from formation_env.errors import ConfigError, DegenerateFormationError
from formation_env.geometry import infeasible_shape_mask
from formation_env.planning._args import _batch_size, _check_shape, _config_array, _frozen, _times

#: Section V: initial/final shape [1 m, 1 m, pi/3], and [0.75 m, 1.5 m, pi/6] in between.
PAPER_SHAPES = ((1.0, 1.0, np.pi / 3), (0.75, 1.5, np.pi / 6), (1.0, 1.0, np.pi / 3))
#: Section V: the shape switches for 14 s < t < 46 s.
PAPER_SWITCH_TIMES = (14.0, 46.0)
#: Duration of the paper's run [s]. Not stated in the paper; inferred from one period of
#: y_Fd = 4 cos(pi t / 30) and the switch times symmetric about 30 s.
PAPER_DURATION = 60.0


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
        from formation_env.planning.kernels import shape_batch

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
