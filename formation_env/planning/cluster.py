"""The planning layer for R >= 3 robots (issue 15; the paper's future work).

A :class:`ClusterPlan` is the paper's plan for the leading triangle (any
:class:`~formation_env.planning.FormationPlan`: its path, heading and shape schedule,
eqs. 3-6) and, for each further robot k = 4..R, its place d_k = (lateral, longitudinal) [m]
in the triangle's frame (:mod:`formation_env.geometry.cluster`), held constant. So q_des
has 2R entries and q_des_dot's follower entries are 0: the followers move with the
triangle's centroid and heading.

:meth:`ClusterPlan.constant` builds one from a path and one of the geometry's shape
families (regular polygon, line abreast, wedge, column: ``q[3:]`` of R robots), the shape
held for the whole run.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from formation_env.errors import ConfigError, InputError
from formation_env.geometry import MIN_DISTANCE, inverse_n
from formation_env.planning.plans import FormationPlan
from formation_env.planning.shapes import ShapeSchedule
from formation_env.validation import as_finite_array

__all__ = ["ClusterPlan"]


class ClusterPlan:
    """q_des(t), q_des_dot(t) of R >= 3 robots: the triangle's plan and the followers' d_k.

    Args:
        plan: the leading triangle's plan (N formations).
        followers: (R - 3, 2) or (N, R - 3, 2) [m]: robot k's (lateral, longitudinal) place
            relative to the triangle's centroid, in its frame (lateral to the right of the
            heading). R - 3 = 0 is the paper's formation.
    Raises:
        ConfigError: followers of the wrong shape or not finite, or a formation in which two
            robots would coincide (closer than MIN_DISTANCE) at one of the plan's shapes.
    """

    def __init__(self, plan: FormationPlan, followers: object) -> None:
        if not isinstance(plan, FormationPlan):
            raise ConfigError(f"plan must be a FormationPlan, got {type(plan).__name__}")
        d = _config_array(followers, "followers")
        n = plan.num_formations
        if d.ndim == 2:
            d = np.broadcast_to(d, (n, *d.shape))
        if d.ndim != 3 or d.shape[0] != n or d.shape[2] != 2:
            raise ConfigError(f"followers must have shape (R - 3, 2) or ({n}, R - 3, 2), got {d.shape}")
        self.plan = plan
        self.followers = np.ascontiguousarray(d)
        self.followers.setflags(write=False)
        self._check_spacing()

    @classmethod
    def constant(cls, plan: FormationPlan, shape: object) -> ClusterPlan:
        """``plan``'s path (and family names) with the R-robot shape ``shape`` held:
        (2R - 3,) = [pF, qF, betaF, d_4, ..., d_R], e.g. :func:`formation_env.geometry.regular_polygon`."""
        s = _config_array(shape, "shape")
        if s.ndim != 1 or s.size < 3 or (s.size - 3) % 2:
            raise ConfigError(f"shape must be [pF, qF, betaF, d_4 ... d_R] (2R - 3 values), got shape "
                              f"{s.shape}")
        n = plan.num_formations
        schedule = ShapeSchedule(np.zeros((n, 0)), np.tile(s[:3], (n, 1, 1)), 0.0)
        return cls(FormationPlan(plan.path, schedule, plan.family), s[3:].reshape(-1, 2))

    @property
    def num_formations(self) -> int:
        return self.plan.num_formations

    @property
    def num_robots(self) -> int:
        """R."""
        return 3 + self.followers.shape[1]

    def __call__(self, t: object) -> tuple[np.ndarray, np.ndarray]:
        """q_des (N, 2R) and q_des_dot (N, 2R) at t (N,) or scalar [s]: the triangle's
        plan (FormationPlan.__call__, the same checks), then the followers' d_k (rate 0)."""
        q3, rate3 = self.plan(t)
        n, f = q3.shape[0], self.followers.shape[1]
        q = np.concatenate([q3, self.followers.reshape(n, 2 * f)], axis=1)
        rate = np.concatenate([rate3, np.zeros((n, 2 * f))], axis=1)
        return q, rate

    def _check_spacing(self) -> None:
        """Every pair of robots >= MIN_DISTANCE apart at each shape the triangle's schedule
        holds (the followers' frame moves with it; a transition passes between two of them)."""
        shapes = self.plan.shape.shapes  # (N, M + 1, 3)
        n, m1 = shapes.shape[:2]
        f = self.followers.shape[1]
        if f == 0:
            return
        q = np.zeros((n, m1, 6 + 2 * f))
        q[..., 3:6] = shapes
        q[..., 6:] = self.followers.reshape(n, 1, 2 * f)
        x = inverse_n(q, check=False).reshape(n, m1, 3 + f, 2)
        for i, j in combinations(range(3 + f), 2):
            gap = np.linalg.norm(x[..., i, :] - x[..., j, :], axis=-1)
            if np.any(gap < MIN_DISTANCE):
                k, s = np.unravel_index(int(np.argmin(gap)), gap.shape)
                raise ConfigError(f"robots {i + 1} and {j + 1} coincide ({gap[k, s]:.3g} m apart < "
                                  f"{MIN_DISTANCE} m) in formation {k} at shape {s} of its schedule")


def _config_array(value: object, name: str) -> np.ndarray:
    """A finite float array of a plan's configuration (ConfigError otherwise)."""
    try:
        return as_finite_array(value, name)
    except InputError as exc:
        raise ConfigError(str(exc)) from None
