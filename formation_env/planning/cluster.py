"""The planning layer for R >= 3 robots (issue 15; the paper's future work).

A :class:`ClusterPlan` is the paper's plan for the leading triangle (any
:class:`~formation_env.planning.FormationPlan`: its path, heading and shape schedule,
eqs. 3-6) and, for each further robot k = 4..R, its place d_k = (lateral, longitudinal) [m]
in the triangle's frame (:mod:`formation_env.geometry.cluster`). The followers change
place when the triangle changes shape, at the same switch times and with the same step or
smoothstep (one place per shape of the triangle's schedule), so the whole R-robot shape
changes as the paper's triangle does; q_des has 2R entries.

:meth:`ClusterPlan.constant` holds one R-robot shape (one of the geometry's families:
regular polygon, line abreast, wedge, column, as ``q[3:]``); :meth:`ClusterPlan.scheduled`
switches between several.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations

import numpy as np

from formation_env.errors import ConfigError
from formation_env.geometry import MIN_DISTANCE, inverse_n
from formation_env.planning._args import _config_array, _times
from formation_env.planning.plans import FormationPlan
from formation_env.planning.shapes import ShapeSchedule

__all__ = ["ClusterPlan"]


class ClusterPlan:
    """q_des(t), q_des_dot(t) of R >= 3 robots: the triangle's plan and the followers' d_k.

    Args:
        plan: the leading triangle's plan (N formations, M shape switches).
        followers: [m] robot k's (lateral, longitudinal) place relative to the triangle's
            centroid, in its frame (lateral to the right of the heading): (R - 3, 2) or
            (N, R - 3, 2) held, or (N, M + 1, R - 3, 2), one per shape of the plan's schedule
            (blended as that schedule blends its shapes). R - 3 = 0 is the paper's formation.
    Raises:
        ConfigError: followers of the wrong shape or not finite, or a formation in which two
            robots would coincide (closer than MIN_DISTANCE) at one of the held shapes (a
            transition between two shapes is not checked).
    """

    def __init__(self, plan: FormationPlan, followers: object) -> None:
        if not isinstance(plan, FormationPlan):
            raise ConfigError(f"plan must be a FormationPlan, got {type(plan).__name__}")
        d = _config_array(followers, "followers")
        n, held = plan.num_formations, plan.shape.num_switches + 1
        if d.ndim == 2:
            d = d[None]
        if d.ndim == 3:
            d = d[:, None]
        if d.ndim != 4 or d.shape[0] not in (1, n) or d.shape[1] not in (1, held) or d.shape[3] != 2:
            raise ConfigError(f"followers must have shape (R - 3, 2), ({n}, R - 3, 2) or "
                              f"({n}, {held}, R - 3, 2), got {np.shape(followers)}")
        self.plan = plan
        self.followers = np.ascontiguousarray(np.broadcast_to(d, (n, held, *d.shape[2:])))
        self.followers.setflags(write=False)
        self._check_spacing()

    @classmethod
    def constant(cls, plan: FormationPlan, shape: object) -> ClusterPlan:
        """``plan``'s path (and family names) with the R-robot ``shape`` held:
        (2R - 3,) = [pF, qF, betaF, d_4, ..., d_R], e.g. :func:`formation_env.geometry.regular_polygon`."""
        return cls.scheduled(plan, [], [shape])

    @classmethod
    def scheduled(cls, plan: FormationPlan, times: Sequence[float], shapes: object,
                  transition: float = 0.0) -> ClusterPlan:
        """``plan``'s path with R-robot shapes (M + 1, 2R - 3) switched at ``times`` (M,) [s]
        (transition [s]: 0 a step, as the paper's, else a smoothstep; ShapeSchedule's rules)."""
        s = _config_array(shapes, "shapes")
        if s.ndim != 2 or s.shape[1] < 3 or (s.shape[1] - 3) % 2:
            raise ConfigError(f"shapes must be (M + 1) rows of [pF, qF, betaF, d_4 ... d_R] (2R - 3 "
                              f"values), got shape {s.shape}")
        if plan.tables is not None:  # its shape comes from its table: no schedule to replace
            raise ConfigError("ClusterPlan.scheduled / constant need an analytic plan (a path and a "
                              "shape schedule), not a tabulated one: use ClusterPlan(plan, followers)")
        n = plan.num_formations
        schedule = ShapeSchedule.tile(times, s[:, :3], n, transition)
        followers = s[None, :, 3:].reshape(1, s.shape[0], (s.shape[1] - 3) // 2, 2)
        return cls(FormationPlan(plan.path, schedule, plan.family), followers)

    @property
    def num_formations(self) -> int:
        return self.plan.num_formations

    @property
    def num_robots(self) -> int:
        """R."""
        return 3 + self.followers.shape[2]

    def __call__(self, t: object) -> tuple[np.ndarray, np.ndarray]:
        """q_des (N, 2R) and q_des_dot (N, 2R) at t (N,) or scalar [s]: the triangle's
        plan (FormationPlan.__call__, the same checks), then the followers' d_k and rates.
        A plan of one formation also takes a 1-D array of M times and returns (M, 2R)
        (the plan along a time grid), as FormationPlan does."""
        from formation_env.planning.kernels import blend_batch

        if self.num_formations == 1 and np.ndim(t) == 1 and np.size(t) > 1:
            rows = np.zeros(np.size(t), dtype=np.intp)
            return ClusterPlan(self.plan.select(rows), self.followers[rows])(t)
        q3, rate3 = self.plan(t)
        n, f = q3.shape[0], self.followers.shape[2]
        if f == 0:  # the paper's triangle
            return q3, rate3
        d, d_rate = np.empty((n, 2 * f)), np.empty((n, 2 * f))
        shape = self.plan.shape
        blend_batch(shape.times, self.followers.reshape(n, -1, 2 * f), shape.transition,
                    _times(t, n), d, d_rate)
        return np.concatenate([q3, d], axis=1), np.concatenate([rate3, d_rate], axis=1)

    def _check_spacing(self) -> None:
        """Every pair of robots >= MIN_DISTANCE apart at each shape the schedule holds."""
        shapes = self.plan.shape.shapes  # (N, M + 1, 3)
        n, held, f = self.followers.shape[:3]
        if f == 0:
            return
        q = np.zeros((n, held, 6 + 2 * f))
        q[..., 3:6] = shapes
        q[..., 6:] = self.followers.reshape(n, held, 2 * f)
        x = inverse_n(q, check=False).reshape(n, held, 3 + f, 2)
        for i, j in combinations(range(3 + f), 2):
            gap = np.linalg.norm(x[..., i, :] - x[..., j, :], axis=-1)
            if np.any(gap < MIN_DISTANCE):
                k, m = np.unravel_index(int(np.argmin(gap)), gap.shape)
                raise ConfigError(f"robots {i + 1} and {j + 1} coincide ({gap[k, m]:.3g} m apart < "
                                  f"{MIN_DISTANCE} m) in formation {k} at shape {m} of its schedule")
