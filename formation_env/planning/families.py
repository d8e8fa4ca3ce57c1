"""Plan factories: the paper's plan, circles, lemniscates, lines, and :func:`random_plan`.

:func:`random_plan` draws per-formation plans of the path families
:data:`~formation_env.planning.constants.FAMILIES`, reproducible per formation seed
whatever the batch size; its arithmetic runs compiled
(:func:`formation_env.planning.kernels.random_plan_rows`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from formation_env.errors import ConfigError
from formation_env.geometry.constants import MIN_DISTANCE, MIN_SIN_BETA
from formation_env.planning._args import (
    _batch_size,
    _config_array,
    _episodes,
    _point,
    _positive,
    _range,
    _seeds,
)
from formation_env.planning.constants import FAMILIES, MIN_PATH_SPEED
from formation_env.planning.paths import _PATH_FIELDS, SinusoidPath
from formation_env.planning.plans import FormationPlan
from formation_env.planning.shapes import ShapeSchedule, paper_schedule
from formation_env.sim.rng import STREAM_RESET, uniform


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
    spec = RandomPlanSpec.build(families, speed_range=speed_range, min_turn_radius=min_turn_radius,
                                start_box=start_box, side_range=side_range, angle_range=angle_range,
                                switch_gap=switch_gap, num_switches=num_switches, transition=transition)
    return spec.draw(seeds_arr, _episodes(episode, seeds_arr.size))


@dataclass(frozen=True, eq=False)
class RandomPlanSpec:
    """:func:`random_plan`'s keywords, checked once (:meth:`build`), and its draw
    (:meth:`draw`): an env re-plans the ~36 formations whose episodes end at every step of a
    4096-formation batch, and re-checking the same keywords each time cost more than the
    draw (~0.1 ms a step). Scenarios build theirs at their first plan.

    Attributes:
        families: the allowed path families (names of :data:`FAMILIES`).
        codes: (F,) int64 their indices into FAMILIES (the kernel's family codes).
        constants: the kernel's cst row (see :func:`~formation_env.planning.kernels.random_plan_rows`).
        num_switches: M.
        transition: the shape transition [s].
        path_certified: every drawn path keeps its speed >= MIN_PATH_SPEED (by construction,
            see random_plan), so SinusoidPath's sampling check is skipped.
        shape_certified: every drawn schedule is valid by construction (sides >= MIN_DISTANCE,
            sin betaF >= MIN_SIN_BETA at both ends of the angle range (sin is concave on
            (0, pi): its minimum there is at an end), gaps above the transition by more than
            the rounding of the running sum of times), so ShapeSchedule's checks are skipped.
    """

    families: tuple[str, ...]
    codes: np.ndarray
    constants: np.ndarray
    num_switches: int
    transition: float
    path_certified: bool
    shape_certified: bool

    @classmethod
    def build(cls, families: Sequence[str] = FAMILIES, *, speed_range: Sequence[float] = (0.1, 0.4),
              min_turn_radius: float = 1.5, start_box: float = 2.0,
              side_range: Sequence[float] = (0.6, 1.6),
              angle_range: Sequence[float] = (np.pi / 8, np.pi / 2),
              switch_gap: Sequence[float] = (8.0, 30.0), num_switches: int = 4,
              transition: float = 0.0) -> RandomPlanSpec:
        """The checked configuration of :func:`random_plan` (its keywords, same meaning and
        defaults; ConfigError naming the bad one)."""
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
        codes = np.array([FAMILIES.index(f) for f in families], dtype=np.int64)
        cst = np.array([v_lo, v_hi, r_min, box, s_lo, s_hi, b_lo, b_hi, g_lo, g_hi,
                        _SMOOTH_SLOPE, 1.0 + _SMOOTH_SLOPE**2, _SMOOTH_FREQ[0],
                        _SMOOTH_FREQ[1] - _SMOOTH_FREQ[0], _LEMNISCATE_RATIO[0],
                        _LEMNISCATE_RATIO[1] - _LEMNISCATE_RATIO[0], _LEMNISCATE_CURVATURE])
        # the running sum of M gaps rounds by <= M ulp(M g_hi): a margin of 1e-12 M g_hi is ample
        shape_ok = (s_lo >= MIN_DISTANCE and min(np.sin(b_lo), np.sin(b_hi)) >= MIN_SIN_BETA
                    and g_lo - width > 1e-12 * max(m, 1) * g_hi)
        return cls(families, codes, cst, m, width, _MIN_SPEED_FRACTION * v_lo > MIN_PATH_SPEED,
                   bool(shape_ok))

    def draw(self, seeds: np.ndarray, episodes: np.ndarray) -> FormationPlan:
        """The plans of formations (seeds[k], episodes[k]): (N,) uint64 each (as
        :func:`random_plan` makes them)."""
        from formation_env.planning.kernels import random_plan_rows

        count, m = seeds.size, self.num_switches
        u = uniform(seeds, episodes, self.draw_step, STREAM_RESET, self.draw_lanes)
        # the arithmetic per formation, compiled (the numpy form was ~60 small array operations)
        family = np.empty(count, dtype=np.int64)
        offset, velocity = np.empty((count, 2)), np.zeros((count, 2))
        amp, freq, phase = np.zeros((3, count, 2, _SMOOTH_TERMS))
        times, shapes = np.empty((count, m)), np.empty((count, m + 1, 3))
        random_plan_rows(u, self.codes, self.constants, family, offset, velocity, amp, freq, phase,
                         times, shapes)
        arrays = (offset, velocity, amp, freq, phase)
        if self.path_certified and all(np.isfinite(a).all() for a in arrays):
            # every family keeps its speed >= 0.467 v_lo (see random_plan): certified by
            # construction, so SinusoidPath's own check (which samples each lemniscate, ~0.1 ms
            # for the ~36 plans an env of 4096 formations redraws per step) can only pass
            path = SinusoidPath._trusted(**dict(zip(_PATH_FIELDS, arrays, strict=True)))
        else:
            path = SinusoidPath(*arrays)
        if self.shape_certified:
            schedule = ShapeSchedule._trusted(times, shapes, np.full(count, self.transition))
        else:
            schedule = ShapeSchedule(times, shapes, self.transition)
        return FormationPlan._trusted(path, schedule, self.family_names[family])

    #: the draw's step counter on STREAM_RESET, and the sinusoid terms per axis it draws
    draw_step = _PLAN_STEP
    num_terms = _SMOOTH_TERMS

    @property
    def draw_lanes(self) -> int:
        """Uniforms per formation of the draw."""
        m = self.num_switches
        return _L_SCHEDULE + m + 3 * (m + 1)

    @cached_property
    def family_names(self) -> np.ndarray:
        """(F,) str: families by their index in the draw (the kernel's family output)."""
        return np.asarray(self.families, dtype=str)
