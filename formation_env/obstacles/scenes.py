"""Obstacle scenes for the on-line planning layer: an off-line plan, the obstacles each
formation meets, and the timed shape change an analytical "scheduled" planner would use.

A :class:`Scene` holds, for n formations,

* ``plan``: the off-line plan (a :class:`~formation_env.planning.plans.FormationPlan` whose
  shape is the constant :data:`~formation_env.obstacles.constants.NOMINAL_SHAPE`): what a
  planner that ignores the obstacles would track;
* ``obstacles``: one :class:`~formation_env.obstacles.field.Obstacles` per formation;
* ``schedule``: the paper's remedy (Section V: a timed shape change designed off-line,
  knowing the obstacles), a :class:`~formation_env.planning.shapes.ShapeSchedule` to use
  instead of ``plan.shape``. A timed shape change only narrows the formation about its
  centroid: it cannot steer around anything, which is what the scenes below test.

:data:`SCENES` maps a name to its factory ``(seeds (n,) uint64, episodes (n,) uint64, dt [s])
-> Scene``; :data:`SCENE_DURATIONS` gives each scene's episode length [s]. Every random
number comes from :func:`formation_env.sim.rng.uniform` (stream STREAM_RESET, step tag
:data:`SCENE_STEP`, a fixed lane per quantity), so formation k's scene is a pure function of
(seeds[k], episodes[k]): the same whatever the batch size or the other formations.

Shapes: a *blend* is ``(1 - l) NOMINAL_SHAPE + l COLUMN_SHAPE`` in [pF, qF, betaF], l on
the grid k / :data:`BLEND_STEPS` (a convex blend of two triangles' parameters is a
triangle). Its lateral half-width (max |lateral| of the robots about the centroid) falls
from 0.5 m (l = 0) to 0.08 m (l = 1); its front extent is 0.58..0.61 m and its rear extent
0.29..0.60 m (measured with :func:`~formation_env.geometry.triangle.inverse`). A quintic
transition of T = :data:`TRANSITION` s sweeps the blends between its two ends, so a
schedule's timing uses the largest front / rear extent over all blends up to its target.

Speed of generation (measured on a loaded 2-core development machine, kernels warm, best
of 5 x 40 calls): a batch of 40 formations takes ~0.8 ms for corridor and gap (~21 us per
formation), 1.5..2.4 ms for obstacle_field (40..60 us per formation) and ~0.12 ms for
paper_obstacles (a cached scene repeated); one formation alone ~170, ~200 and ~115 us per
call (fixed costs: the draw, the schedule's checks). About half of a batch's time is
building one (checked) Obstacles per formation, the only per-formation Python loop besides
the field's greedy acceptance (integer bit masks, ~24 steps a formation).

Units: metres, seconds, radians. The along-path coordinate s of a straight plan is the
distance travelled from the start (the origin); the lateral coordinate is positive on the
formation's left (the path direction is (sin psi, cos psi), psi clockwise from +y, so
"left" is (-cos psi, sin psi)).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from types import MappingProxyType

import numpy as np

from formation_env.errors import ConfigError
from formation_env.obstacles.constants import COLUMN_SHAPE, NOMINAL_SHAPE, ROBOT_RADIUS
from formation_env.obstacles.field import Obstacles
from formation_env.planning._args import _episodes, _seeds
from formation_env.planning.paths import SinusoidPath
from formation_env.planning.plans import FormationPlan
from formation_env.planning.shapes import PAPER_DURATION, ShapeSchedule, paper_schedule
from formation_env.sim.rng import STREAM_RESET, uniform
from formation_env.validation import config_real

__all__ = [
    "BLEND_STEPS",
    "CLEARANCE_MARGIN",
    "MIXED",
    "SCENES",
    "SUITE",
    "SCENE_DURATIONS",
    "SCENE_STEP",
    "SPEED_RANGE",
    "TRANSITION",
    "Scene",
    "SceneFactory",
    "blend_extents",
    "blend_shape",
    "corridor_scene",
    "fitting_blend",
    "gap_scene",
    "mixed_scene",
    "obstacle_field_scene",
    "paper_obstacles_scene",
]

#: rng "step" tag of every scene draw ("scen"): no other STREAM_RESET draw uses it.
SCENE_STEP = 0x7363656E
#: Duration [s] of a scheduled shape change (quintic smoothstep centred on the switch time).
TRANSITION = 4.0
#: Spare [m] a schedule leaves between a robot's footprint and an obstacle, per side, and
#: between the footprint and the start / end of an obstacle region along the path.
CLEARANCE_MARGIN = 0.05
#: Centroid speed range [m/s] of the straight plans (uniform).
SPEED_RANGE = (0.2, 0.35)
#: Blends are l = k / BLEND_STEPS, k = 0..BLEND_STEPS (a 1 cm-ish grid of widths).
BLEND_STEPS = 100

_NOMINAL = np.array(NOMINAL_SHAPE)
_COLUMN = np.array(COLUMN_SHAPE)
# The narrowest footprint: the column's robots span 0.16 m laterally, 0.46 m with radii.
_COLUMN_WIDTH = 0.46
# The nominal triangle's: 1.0 m between R2 and R3, 1.3 m with radii.
_NOMINAL_WIDTH = 1.3

# corridor
CORRIDOR_START = (3.0, 5.0)  #: s_in [m]
CORRIDOR_LENGTH = (4.0, 7.0)  #: L [m]
#: free width W [m]: a column fits with 0.1 m spare per side, the nominal triangle does not
CORRIDOR_WIDTH = (_COLUMN_WIDTH + 0.2, _NOMINAL_WIDTH - 0.15)
#: the corridor's entrance and exit faces reach this far out from each wall [m]
CORRIDOR_FACE = 6.0
# gap
GAP_DISTANCE = (5.0, 8.0)  #: s_w [m]
GAP_WALL_HALF_LENGTH = 6.0  #: the wall reaches this far to each side of the path [m]
#: opening g [m]: from "only a column fits" to "the nominal triangle fits"
GAP_WIDTH = (_COLUMN_WIDTH + 2 * CLEARANCE_MARGIN, _NOMINAL_WIDTH + 0.3)
GAP_OFFSET = (-1.0, 1.0)  #: the opening's centre, lateral [m]
# obstacle field
FIELD_ALONG = (4.0, 10.0)  #: circle centres, along the path [m]
FIELD_LATERAL = (-2.5, 2.5)  #: circle centres, lateral [m]
FIELD_RADIUS = (0.2, 0.5)  #: [m]
FIELD_COUNT = (3, 6)  #: target number of circles (inclusive)
FIELD_ON_PATH = 0.3  #: the first circle's centre is within this of the path [m]
FIELD_GAP = 1.5  #: edge-to-edge distance between any two circles, at least [m]
FIELD_CANDIDATES = 24  #: candidate circles drawn (the first one on the path), accepted greedily
FIELD_BLEND = 0.5  #: l of the field's schedule
FIELD_MARGIN = 1.0  #: the schedule is contracted within this of the field's box [m]

# lanes of the uniform draw
_L_SPEED, _L_HEADING, _L_A, _L_B, _L_C = 0, 1, 2, 3, 4
_L_COUNT, _L_CIRCLES = 2, 3  # field: count, then 3 lanes (along, lateral, radius) per candidate


@dataclass(frozen=True, eq=False)
class Scene:
    """n formations' obstacle scenario.

    Attributes:
        plan: the off-line plan of the n formations (constant NOMINAL_SHAPE).
        obstacles: one :class:`Obstacles` per formation (world frame, metres; formations of
            a deterministic scene share one object).
        schedule: (n formations) the shape schedule a "scheduled" on-line planner tracks
            instead of ``plan.shape`` (designed off-line knowing the obstacles).
    """

    plan: FormationPlan
    obstacles: tuple[Obstacles, ...]
    schedule: ShapeSchedule

    def __post_init__(self) -> None:
        n = self.plan.num_formations
        if len(self.obstacles) != n or self.schedule.num_formations != n:
            raise ConfigError(f"scene: the plan has {n} formations but there are "
                              f"{len(self.obstacles)} obstacle sets and "
                              f"{self.schedule.num_formations} schedules")

    @property
    def num_formations(self) -> int:
        return self.plan.num_formations


#: (seeds (n,) uint64, episodes (n,) uint64, dt [s]) -> Scene
SceneFactory = Callable[[np.ndarray, np.ndarray, float], Scene]


# --------------------------------------------------------------------------------------
# blends


def blend_shape(l: float | np.ndarray) -> np.ndarray:
    """(..., 3) shape ``(1 - l) NOMINAL_SHAPE + l COLUMN_SHAPE`` [pF m, qF m, betaF rad]."""
    lam = np.asarray(l, dtype=np.float64)[..., None]
    return (1.0 - lam) * _NOMINAL + lam * _COLUMN


@lru_cache(maxsize=1)
def blend_extents() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(BLEND_STEPS + 1,) arrays over l = k / BLEND_STEPS: the robots' lateral half-width
    (max |lateral|), and the largest front and rear extents (along the heading, from the
    centroid) over every blend l' <= l, [m], robot radius excluded. Read-only, cached."""
    from formation_env.geometry.triangle import inverse

    q = np.zeros((BLEND_STEPS + 1, 6))
    q[:, 3:] = blend_shape(np.arange(BLEND_STEPS + 1) / BLEND_STEPS)
    x = inverse(q)  # heading 0: lateral = x, along the path = y
    half = np.abs(x[:, 0::2]).max(axis=1)
    front = np.maximum.accumulate(x[:, 1::2].max(axis=1))
    rear = np.maximum.accumulate(-x[:, 1::2].min(axis=1))
    for arr in (half, front, rear):
        arr.setflags(write=False)
    return half, front, rear


def fitting_blend(width: np.ndarray) -> np.ndarray:
    """(n,) index k of the largest blend (smallest l = k / BLEND_STEPS) whose footprint
    (2 half-width + 2 ROBOT_RADIUS) plus CLEARANCE_MARGIN per side fits ``width`` (n,) [m];
    BLEND_STEPS (the column) when none does."""
    half = blend_extents()[0]
    need = 2.0 * (half + ROBOT_RADIUS + CLEARANCE_MARGIN)
    fits = need[None, :] <= np.asarray(width, dtype=np.float64)[:, None] + 1e-12
    return np.where(fits.any(axis=1), np.argmax(fits, axis=1), BLEND_STEPS)


def _passage(k: np.ndarray, speed: np.ndarray, s_start: np.ndarray, s_end: np.ndarray,
             margin: float) -> ShapeSchedule:
    """Schedule: NOMINAL, blend k from before the region [s_start, s_end] (along the path,
    m) until after it, NOMINAL again; no switch (+inf) where k = 0.

    The first transition ends when the front footprint (front extent + ROBOT_RADIUS) is
    ``margin`` before s_start; the second starts when the rear footprint is ``margin`` past
    s_end (extents: the largest over the blends the transitions sweep).
    """
    _, front, rear = blend_extents()
    half_t = TRANSITION / 2.0
    t_on = (s_start - margin - ROBOT_RADIUS - front[k]) / speed - half_t
    t_off = (s_end + margin + ROBOT_RADIUS + rear[k]) / speed + half_t
    if np.any(t_on <= half_t):  # never with the scenes' ranges (min 4.3 s); a guard
        raise ConfigError("scene: an obstacle is too close to the start for a timed shape change")
    none = k == 0
    times = np.stack([np.where(none, np.inf, t_on), np.where(none, np.inf, t_off)], axis=1)
    shapes = np.repeat(_NOMINAL[None, None], k.size, axis=0).repeat(3, axis=1)
    shapes[:, 1] = blend_shape(k / BLEND_STEPS)
    with np.errstate(invalid="ignore"):  # its check's inf - inf (padding) is nan: fine
        return ShapeSchedule(times, shapes, TRANSITION)


# --------------------------------------------------------------------------------------
# straight plans


def _draw(seeds: object, episodes: object, dt: float, lanes: int) -> np.ndarray:
    seeds_arr = _seeds(seeds, None)
    config_real(dt, "dt", low=0.0, strict=True)
    return uniform(seeds_arr, _episodes(episodes, seeds_arr.size), SCENE_STEP, STREAM_RESET, lanes)


def _span(u: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
    return bounds[0] + (bounds[1] - bounds[0]) * u


def _straight(u: np.ndarray) -> tuple[FormationPlan, np.ndarray, np.ndarray, np.ndarray]:
    """Straight plans from the origin (speed, heading lanes of u): the plan (constant
    NOMINAL_SHAPE), speed (n,) [m/s], path direction (n, 2) and left normal (n, 2)."""
    n = u.shape[0]
    speed = _span(u[:, _L_SPEED], SPEED_RANGE)
    psi = -np.pi + 2.0 * np.pi * u[:, _L_HEADING]
    direction = np.stack([np.sin(psi), np.cos(psi)], axis=1)
    left = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
    empty = np.zeros((n, 2, 0))
    # valid by construction (a line of speed >= 0.2 m/s, a constant triangle): the checks of
    # SinusoidPath and ShapeSchedule cost ~2/3 of a one-formation scene, so they are skipped
    path = SinusoidPath._trusted(offset=np.zeros((n, 2)), velocity=speed[:, None] * direction,
                                 amplitude=empty, frequency=empty, phase=empty)
    plan = FormationPlan._trusted(path, _nominal(n), np.full(n, "line"))
    return plan, speed, direction, left


def _nominal(n: int) -> ShapeSchedule:
    """The constant NOMINAL_SHAPE for n formations (no checks: it is a triangle)."""
    return ShapeSchedule._trusted(np.zeros((n, 0)), np.tile(_NOMINAL, (n, 1, 1)), np.zeros(n))


def _world(s: np.ndarray, y: np.ndarray, direction: np.ndarray, left: np.ndarray) -> np.ndarray:
    """(n, ..., 2) world points of path coordinates s (along), y (lateral) (n, ...) [m]."""
    extra = (None,) * (s.ndim - 1)
    d, lft = direction[(slice(None), *extra)], left[(slice(None), *extra)]
    return s[..., None] * d + y[..., None] * lft


def corridor_scene(seeds: np.ndarray, episodes: np.ndarray, dt: float) -> Scene:
    """A straight corridor a column passes and the nominal triangle does not.

    Plan: a straight line from the origin, speed U[0.2, 0.35] m/s, heading U[-pi, pi).
    Obstacles: two parallel walls along the path, from s_in ~ U[3, 5] m to s_out = s_in + L,
    L ~ U[4, 7] m, at lateral +-W/2 with the free width W ~ U[0.66, 1.15] m, closed by
    faces across the path at s_in and s_out reaching 6 m out from each wall (a tunnel
    through a thick wall: without the entrance faces a triangle straddling a zero-thickness
    wall, R1 inside and R2 outside, would pass for W < 0.7 m, and any formation could go
    round walls only 4..7 m long; the six segments are, in order, the left and right
    walls, the left and right entrance faces, the left and right exit faces). A column
    (0.46 m wide with the robots' radii) fits with >= 0.1 m spare per side, the nominal
    triangle (1.3 m) never fits: its robots R2, R3 at +-0.5 m come within <= 0.075 m <
    ROBOT_RADIUS of the walls (at +-W/2 <= 0.575 m), so tracking the plan's shape collides
    and only narrowing passes: this forces a shape change.
    Schedule: the largest blend whose footprint + 0.05 m per side fits W (l on a 0.01 grid),
    reached (T = 4 s quintic) before the front footprint is within 0.05 m of s_in, held
    until the rear footprint is 0.05 m past s_out, then NOMINAL again; its desired robots
    keep >= 0.05 m clearance from the walls. Switch times >= 4.2 s > T / 2.
    Duration 80 s: at 0.2 m/s the rear passes s_out <= 12 m by >= 3 m (and the schedule is
    back to NOMINAL by 68 s).

    ``dt`` [s] (> 0) is checked but unused: the scene is analytic in time.
    """
    u = _draw(seeds, episodes, dt, 5)
    plan, speed, direction, left = _straight(u)
    s_in = _span(u[:, _L_A], CORRIDOR_START)
    s_out = s_in + _span(u[:, _L_B], CORRIDOR_LENGTH)
    width = _span(u[:, _L_C], CORRIDOR_WIDTH)
    w, face = width / 2.0, width / 2.0 + CORRIDOR_FACE
    # (n, 6 segments, 2 ends): the two walls, then the entrance and exit faces (left, right)
    s = np.stack([s_in, s_out, s_in, s_out, s_in, s_in, s_in, s_in, s_out, s_out, s_out, s_out], axis=1)
    y = np.stack([w, w, -w, -w, w, face, -w, -face, w, face, -w, -face], axis=1)
    ends = _world(s, y, direction, left).reshape(-1, 6, 4)  # (n, segment, [ax ay bx by])
    obstacles = tuple(Obstacles(segments=e) for e in ends)
    schedule = _passage(fitting_blend(width), speed, s_in, s_out, CLEARANCE_MARGIN)
    return Scene(plan, obstacles, schedule)


def gap_scene(seeds: np.ndarray, episodes: np.ndarray, dt: float) -> Scene:
    """A wall across the path with one opening, of random width and offset.

    Plan: straight, as :func:`corridor_scene`. Obstacles: a wall perpendicular to the path at
    s_w ~ U[5, 8] m, from lateral -6 m to +6 m, as two segments leaving an opening of width
    g ~ U[0.56, 1.6] m (from "only a column fits, with 0.05 m per side" to "the nominal
    triangle fits with 0.15 m per side") centred at lateral o ~ U[-1, 1] m. The straight
    nominal plan passes only if the opening is wide and central (|o| + 0.65 m <= g / 2);
    otherwise it hits the wall: this forces a shape change (narrow gaps) and a lateral
    deviation (offset gaps).
    Schedule: the largest blend whose footprint + 0.05 m per side fits g (NOMINAL, no
    switch, when it fits), timed as the corridor's around s_w. A timed shape change cannot
    move the centroid off the path, so it passes a central opening but not an offset one:
    expected, that is what an on-line planner must add.
    Duration 60 s: at 0.2 m/s the rear passes s_w <= 8 m by >= 3 m.

    ``dt`` [s] (> 0) is checked but unused.
    """
    u = _draw(seeds, episodes, dt, 5)
    plan, speed, direction, left = _straight(u)
    s_w = _span(u[:, _L_A], GAP_DISTANCE)
    g = _span(u[:, _L_B], GAP_WIDTH)
    o = _span(u[:, _L_C], GAP_OFFSET)
    h = GAP_WALL_HALF_LENGTH
    y = np.stack([np.full_like(o, -h), o - g / 2, o + g / 2, np.full_like(o, h)], axis=1)
    ends = _world(np.repeat(s_w[:, None], 4, axis=1), y, direction, left).reshape(-1, 2, 4)
    obstacles = tuple(Obstacles(segments=e) for e in ends)
    schedule = _passage(fitting_blend(g), speed, s_w, s_w, CLEARANCE_MARGIN)
    return Scene(plan, obstacles, schedule)


def _field_circles(u: np.ndarray) -> tuple[np.ndarray, list[list[int]]]:
    """(n, FIELD_CANDIDATES, 3) candidate circles [along, lateral, r] in path coordinates
    and, per formation, the indices of the accepted ones: candidates taken in order, each
    accepted if fewer than the drawn count are and it is >= FIELD_GAP (edge to edge) from
    every accepted one. Candidate 0 (on the path) is always accepted."""
    n, m = u.shape[0], FIELD_CANDIDATES
    span = FIELD_COUNT[1] - FIELD_COUNT[0] + 1
    count = FIELD_COUNT[0] + np.minimum((u[:, _L_COUNT] * span).astype(np.int64), span - 1)
    cand = u[:, _L_CIRCLES:_L_CIRCLES + 3 * m].reshape(n, m, 3)
    circles = np.empty((n, m, 3))
    circles[..., 0] = _span(cand[..., 0], FIELD_ALONG)
    circles[..., 1] = _span(cand[..., 1], FIELD_LATERAL)
    circles[:, 0, 1] = _span(cand[:, 0, 1], (-FIELD_ON_PATH, FIELD_ON_PATH))
    circles[..., 2] = _span(cand[..., 2], FIELD_RADIUS)
    # every pair's edge-to-edge distance at once; compat[k, j] has bit i set when candidates
    # i and j of formation k are far enough apart, so the greedy pass is integer arithmetic
    x, y, r = circles[..., 0], circles[..., 1], circles[..., 2]
    gap = np.hypot(x[:, :, None] - x[:, None], y[:, :, None] - y[:, None]) - (r[:, :, None] + r[:, None])
    compat = ((gap >= FIELD_GAP) * (1 << np.arange(m, dtype=np.int64))).sum(axis=2).tolist()
    accepted = []
    for row, target in zip(compat, count.tolist(), strict=True):
        taken, bits = [0], 1
        for j in range(1, m):
            if len(taken) == target:
                break
            if bits & ~row[j] == 0:
                taken.append(j)
                bits |= 1 << j
        accepted.append(taken)
    return circles, accepted


def obstacle_field_scene(seeds: np.ndarray, episodes: np.ndarray, dt: float) -> Scene:
    """Scattered circles across the path: passable by going around, not by shrinking.

    Plan: straight, as :func:`corridor_scene`. Obstacles: 3..6 circles (the target count is
    uniform; 24 candidates are drawn and accepted greedily, so a crowded draw may keep
    fewer: measured over 20000 draws, 3 / 4 / 5 / 6 circles in 29 / 39 / 27 / 5 %, 2 in
    0.1 %, never fewer than 1), radius U[0.2, 0.5] m, centres uniform in the box along
    [4, 10] m x lateral [-2.5, 2.5] m, pairwise >= 1.5 m apart edge to edge (the nominal
    triangle, 1.3 m wide, fits between any two). The first circle's centre is within 0.3 m
    of the path, so the plan's lead robot R1 (on the path) comes within 0.1 m < its radius
    of it: the straight plan collides, whatever the shape. This forces a detour.
    Schedule: the blend l = 0.5 (0.57 m between R2 and R3 instead of 1 m) while the
    formation is within 1 m of the field's box (front footprint reaches 3 m .. rear footprint
    leaves 11 m), NOMINAL otherwise: an honest "contract in the cluttered region" schedule,
    which still hits the on-path circle.
    Duration 70 s: at 0.2 m/s the rear passes the farthest circle edge (<= 10.5 m) by >= 3 m.

    ``dt`` [s] (> 0) is checked but unused.
    """
    u = _draw(seeds, episodes, dt, _L_CIRCLES + 3 * FIELD_CANDIDATES)
    plan, speed, direction, left = _straight(u)
    circles, accepted = _field_circles(u)
    centres = _world(circles[..., 0], circles[..., 1], direction, left)
    world = np.concatenate([centres, circles[..., 2:]], axis=2)
    obstacles = tuple(Obstacles(circles=w[a]) for w, a in zip(world, accepted, strict=True))
    n = u.shape[0]
    k = np.full(n, round(FIELD_BLEND * BLEND_STEPS))
    schedule = _passage(k, speed, np.full(n, FIELD_ALONG[0] - FIELD_MARGIN),
                        np.full(n, FIELD_ALONG[1] + FIELD_MARGIN), 0.0)
    return Scene(plan, obstacles, schedule)


# --------------------------------------------------------------------------------------
# the paper's run

#: paper_obstacles' circles: (time on the paper's path [s], side (+1 left, -1 right),
#: radius [m], edge distance from the path [m]). Centre = path(t) + side (edge + r) left(t).
#: Chosen (a search over t in [19, 41] s, r in [0.2, 0.5] m, edge in [0.55, 0.7] m) for the
#: largest slack of both guarantees; the inside of the bend (left) near t = 30 s is the
#: outside the nominal rear robot sweeps least, the right side there is infeasible (the
#: middle shape's rear robot R3 swings out). Slack >= 0.033 m on the 0.1 s grid.
PAPER_CIRCLES = (
    (20.0, -1, 0.5, 0.62),
    (22.0, +1, 0.2, 0.60),
    (30.0, +1, 0.5, 0.61),
    (38.0, +1, 0.2, 0.60),
    (40.0, -1, 0.2, 0.61),
)
#: The paper-schedule plan's desired robots keep at least ROBOT_RADIUS + this from them [m].
PAPER_CLEARANCE = 0.15


@lru_cache(maxsize=1)
def _paper_scene() -> Scene:
    """The one-formation paper_obstacles scene (cached: the same for every seed)."""
    from formation_env.planning.families import paper_plan

    paper = paper_plan(1)
    plan = FormationPlan(paper.path, ShapeSchedule.constant(NOMINAL_SHAPE, 1), paper.family)
    t = np.array([c[0] for c in PAPER_CIRCLES])
    q = plan.select(np.zeros(t.size, dtype=np.intp))(t)[0]
    left = np.stack([-np.cos(q[:, 2]), np.sin(q[:, 2])], axis=1)
    side = np.array([c[1] for c in PAPER_CIRCLES], dtype=np.float64)
    r = np.array([c[2] for c in PAPER_CIRCLES])
    edge = np.array([c[3] for c in PAPER_CIRCLES])
    centres = q[:, :2] + (side * (edge + r))[:, None] * left
    return Scene(plan, (Obstacles(circles=np.c_[centres, r]),), paper_schedule(1))


def paper_obstacles_scene(seeds: np.ndarray, episodes: np.ndarray, dt: float) -> Scene:
    """The paper's run (Section V) with obstacles where its shape change is needed.

    Deterministic (seeds and episodes only set n). Plan: the paper's path x = 0.2 t,
    y = 4 cos(pi t / 30) [m] with the constant NOMINAL_SHAPE. Obstacles: five circles
    (:data:`PAPER_CIRCLES`) beside the path at t = 20, 22, 30, 38, 40 s, both sides, inside
    the paper's narrowed interval 14 s < t < 46 s but >= 5 s after its step (the robots take
    a few seconds to converge). The paper-schedule plan's desired robots keep >= ROBOT_RADIUS
    + 0.15 m from every circle over [0, 60] s (0.1 s grid; >= 0.33 m measured), while the
    nominal plan's come within ~0.11 m < ROBOT_RADIUS (collide) of each.
    Schedule: ``paper_schedule(n)`` exactly (steps at 14 s and 46 s), so the scheduled
    planner reproduces the paper's run. Duration 60 s (the paper's).

    ``dt`` [s] (> 0) is checked but unused.
    """
    n = _seeds(seeds, None).size
    _episodes(episodes, n)
    config_real(dt, "dt", low=0.0, strict=True)
    one = _paper_scene()
    plan = FormationPlan._trusted(one.plan.path.select(np.zeros(n, dtype=np.intp)),
                                  ShapeSchedule.constant(NOMINAL_SHAPE, n), np.full(n, "paper"))
    return Scene(plan, one.obstacles * n, paper_schedule(n))


#: The random scenes a training scenario mixes (``mixed``), and the ones the obstacle
#: benchmark runs (the paper's too).
MIXED = ("corridor", "gap", "obstacle_field")
SUITE = (*MIXED, "paper_obstacles")
#: rng step tag of the mixed scene's choice (apart from SCENE_STEP: the chosen scene's own
#: draws are the same as when it is asked for alone)
MIXED_STEP = 0x6D697864


def mixed_scene(seeds: np.ndarray, episodes: np.ndarray, dt: float) -> Scene:
    """Each formation's episode is one of :data:`MIXED`, chosen uniformly from its own
    (seed, episode) (so the batch size does not matter), then drawn as that scene alone
    (formation k's corridor is the one ``corridor`` gives it). For training agents that
    steer around obstacles: the benchmark's scenes' seeds (10**6 + k) stay unseen."""
    seeds_arr = _seeds(seeds, None)
    episodes_arr = _episodes(episodes, seeds_arr.size)
    config_real(dt, "dt", low=0.0, strict=True)
    u = uniform(seeds_arr, episodes_arr, MIXED_STEP, STREAM_RESET, 1)[:, 0]
    kind = np.minimum((u * len(MIXED)).astype(np.int64), len(MIXED) - 1)
    parts = [(idx, SCENES[name](seeds_arr[idx], episodes_arr[idx], dt))
             for j, name in enumerate(MIXED) if (idx := np.flatnonzero(kind == j)).size]
    order = np.argsort(np.concatenate([idx for idx, _ in parts]), kind="stable")
    plan = FormationPlan.concatenate([sc.plan for _, sc in parts]).select(order)
    schedule = FormationPlan.concatenate([FormationPlan(sc.plan.path, sc.schedule, sc.plan.family)
                                          for _, sc in parts]).shape.select(order)
    obstacles = [o for _, sc in parts for o in sc.obstacles]
    return Scene(plan, tuple(obstacles[i] for i in order), schedule)


SCENES: Mapping[str, SceneFactory] = MappingProxyType({
    "corridor": corridor_scene,
    "gap": gap_scene,
    "obstacle_field": obstacle_field_scene,
    "paper_obstacles": paper_obstacles_scene,
    "mixed": mixed_scene,
})
#: Episode length [s] of each scene (the plan is >= 3 m past its obstacles by then at the
#: slowest speed; the paper's run is 60 s).
SCENE_DURATIONS: Mapping[str, float] = MappingProxyType({
    "corridor": 80.0,
    "gap": 60.0,
    "obstacle_field": 70.0,
    "paper_obstacles": PAPER_DURATION,
    "mixed": 80.0,  # the longest of MIXED's
})
