"""Obstacle scenes (formation_env.obstacles.scenes): each scene's guarantees measured on the
desired robot positions (geometry.inverse of the plan) with Obstacles.clearance over a
time grid, the parameter ranges recovered from the obstacles in path coordinates, and the
per-formation reproducibility of the draws."""

from __future__ import annotations

from types import MappingProxyType

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation_env.errors import ConfigError
from formation_env.geometry.triangle import inverse
from formation_env.obstacles import Obstacles
from formation_env.obstacles.constants import COLUMN_SHAPE, NOMINAL_SHAPE, ROBOT_RADIUS
from formation_env.obstacles.scenes import (
    CLEARANCE_MARGIN,
    SCENE_DURATIONS,
    SCENES,
    TRANSITION,
    Scene,
    blend_shape,
    fitting_blend,
)
from formation_env.planning.families import paper_plan
from formation_env.planning.plans import FormationPlan
from formation_env.planning.shapes import ShapeSchedule, paper_schedule

DT = 0.1
RANDOM = ("corridor", "gap", "obstacle_field")
N = 48  # formations per batch of the geometric checks


def _batch(name: str, n: int = N, first: int = 0, episode: int = 0) -> Scene:
    seeds = np.arange(first, first + n, dtype=np.uint64)
    return SCENES[name](seeds, np.full(n, episode, dtype=np.uint64), DT)


def _grid(name: str) -> np.ndarray:
    return np.arange(0.0, SCENE_DURATIONS[name] + 1e-9, DT)


def _robots(plan: FormationPlan, k: int, t: np.ndarray, schedule: ShapeSchedule | None = None) -> np.ndarray:
    """(T, 3, 2) desired robot positions of formation k over times t, with the plan's shape
    or ``schedule``'s."""
    one = FormationPlan(plan.path.select([k]), (plan.shape if schedule is None else schedule).select([k]))
    return inverse(one(t)[0]).reshape(-1, 3, 2)


def _frame(plan: FormationPlan, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Direction and left normal of straight formation k (from its path's velocity)."""
    v = np.asarray(plan.path.velocity[k])
    d = v / np.hypot(*v)
    return d, np.array([-d[1], d[0]])


def _path_coords(points: np.ndarray, plan: FormationPlan, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(along, lateral) of world points (..., 2) for straight formation k (start: origin)."""
    d, left = _frame(plan, k)
    p = points - np.asarray(plan.path.offset[k])
    return p @ d, p @ left


def _clearance(scene: Scene, k: int, scheduled: bool, t: np.ndarray,
               obstacles: Obstacles | None = None) -> np.ndarray:
    """(T,) the smallest clearance of formation k's desired robots (footprint ROBOT_RADIUS)."""
    x = _robots(scene.plan, k, t, scene.schedule if scheduled else None)
    obs = scene.obstacles[k] if obstacles is None else obstacles
    return obs.clearance(x, ROBOT_RADIUS).min(axis=1)


def _same(a: Scene, b: Scene) -> bool:
    """Equal plans (path, shape), obstacles and schedules, formation by formation."""
    arrays = [(getattr(a.plan.path, f), getattr(b.plan.path, f))
              for f in ("offset", "velocity", "amplitude", "frequency", "phase")]
    for s, r in ((a.plan.shape, b.plan.shape), (a.schedule, b.schedule)):
        arrays += [(s.times, r.times), (s.shapes, r.shapes), (s.transition, r.transition)]
    return (all(x.shape == y.shape and np.array_equal(x, y) for x, y in arrays)
            and len(a.obstacles) == len(b.obstacles)
            and all(o == p for o, p in zip(a.obstacles, b.obstacles, strict=True)))


def _half_width(l: np.ndarray) -> np.ndarray:
    """Max |lateral| of the robots of blend(s) l [m], from geometry.inverse directly."""
    q = np.zeros((np.size(l), 6))
    q[:, 3:] = (1 - np.atleast_1d(l))[:, None] * np.array(NOMINAL_SHAPE) + np.atleast_1d(l)[:, None] * \
        np.array(COLUMN_SHAPE)
    return np.abs(inverse(q)[:, 0::2]).max(axis=1)


# ------------------------------------------------------------------------------ API


def test_api() -> None:
    assert isinstance(SCENES, MappingProxyType) and isinstance(SCENE_DURATIONS, MappingProxyType)
    names = {"corridor", "gap", "obstacle_field", "paper_obstacles", "mixed"}
    assert set(SCENES) == set(SCENE_DURATIONS) == names
    for factory in SCENES.values():
        scene = factory(np.arange(3, dtype=np.uint64), np.zeros(3, dtype=np.uint64), DT)
        assert isinstance(scene, Scene) and scene.num_formations == 3
        assert len(scene.obstacles) == 3 and all(isinstance(o, Obstacles) and len(o) for o in scene.obstacles)
        assert scene.plan.shape.num_switches == 0
        np.testing.assert_array_equal(scene.plan.shape.shapes[:, 0], np.tile(NOMINAL_SHAPE, (3, 1)))
        # the schedule is a valid ShapeSchedule (re-validated from its arrays)
        s = scene.schedule
        with np.errstate(invalid="ignore"):
            ShapeSchedule(s.times, s.shapes, s.transition)
        assert s.num_formations == 3
        with pytest.raises(ConfigError):
            factory(np.arange(3, dtype=np.uint64), np.zeros(3, dtype=np.uint64), 0.0)
        with pytest.raises(ConfigError):
            factory(np.array([-1, 2]), np.zeros(2, dtype=np.uint64), DT)
    with pytest.raises(ConfigError):
        Scene(_batch("gap", 2).plan, _batch("gap", 3).obstacles, _batch("gap", 2).schedule)


@pytest.mark.parametrize("name", list(SCENES))
def test_batch_size_independent_and_deterministic(name: str) -> None:
    seeds = np.array([7, 0, 2**63 + 5, 123456789, 42], dtype=np.uint64)
    episodes = np.array([3, 0, 1, 2**40, 9], dtype=np.uint64)
    together = SCENES[name](seeds, episodes, DT)
    for k in range(5):
        alone = SCENES[name](seeds[k:k + 1], episodes[k:k + 1], 0.05)
        sub = Scene(together.plan.select([k]), together.obstacles[k:k + 1], together.schedule.select([k]))
        assert _same(alone, sub), (name, k)
    assert _same(together, SCENES[name](seeds.copy(), episodes.copy(), DT))


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**64 - 1), episode=st.integers(0, 2**32), n=st.integers(1, 6),
       name=st.sampled_from(list(SCENES)))
def test_formation_depends_only_on_its_seed_and_episode(seed: int, episode: int, n: int, name: str) -> None:
    seeds = np.uint64(seed) + np.arange(n, dtype=np.uint64)  # wraps modulo 2**64
    batch = SCENES[name](seeds, np.full(n, episode, dtype=np.uint64), DT)
    last = SCENES[name](seeds[-1:], np.full(1, episode, dtype=np.uint64), DT)
    sub = Scene(batch.plan.select([n - 1]), batch.obstacles[-1:], batch.schedule.select([n - 1]))
    assert _same(last, sub)


@pytest.mark.parametrize("name", RANDOM)
def test_episodes_and_seeds_differ(name: str) -> None:
    a, b, c = _batch(name, 4), _batch(name, 4, episode=1), _batch(name, 4, first=100)
    for other in (b, c):
        assert all(o != p for o, p in zip(a.obstacles, other.obstacles, strict=True))
        assert not np.array_equal(a.plan.path.velocity, other.plan.path.velocity)


def test_straight_plans() -> None:
    for name in RANDOM:
        scene = _batch(name, 200)
        v = np.asarray(scene.plan.path.velocity)
        speed = np.hypot(v[:, 0], v[:, 1])
        assert speed.min() >= 0.2 and speed.max() <= 0.35 and np.ptp(speed) > 0.1
        np.testing.assert_array_equal(scene.plan.path.offset, 0.0)
        assert scene.plan.path.num_terms == 0
        heading = np.arctan2(v[:, 0], v[:, 1])  # psi: clockwise from +y
        assert np.histogram(heading, bins=4, range=(-np.pi, np.pi))[0].min() > 20


# ------------------------------------------------------------------------------ corridor


def test_corridor() -> None:
    scene, t = _batch("corridor"), _grid("corridor")
    half = _half_width(np.linspace(0, 1, 101))
    for k in range(N):
        along, lat = _path_coords(scene.obstacles[k].segments.reshape(-1, 2, 2), scene.plan, k)
        s_in, s_out = along.min(), along.max()
        width = np.ptp(lat[:2])
        np.testing.assert_allclose(np.abs(lat[:2]), width / 2, atol=1e-12)  # walls: centred, parallel
        np.testing.assert_allclose(along[:2], [[s_in, s_out]] * 2, atol=1e-12)
        # faces across the path at both ends, 6 m outwards from each wall
        faces = np.repeat([s_in, s_in, s_out, s_out], 2).reshape(4, 2)
        np.testing.assert_allclose(along[2:], faces, atol=1e-12)
        np.testing.assert_allclose(np.abs(lat[2:]), np.tile([width / 2, width / 2 + 6], (4, 1)), atol=1e-12)
        assert 3 <= s_in <= 5 and 4 <= s_out - s_in <= 7
        assert 0.46 + 0.2 - 1e-12 <= width <= 1.3 - 0.15 + 1e-12
        assert _clearance(scene, k, False, t).min() < 0  # the nominal triangle collides
        assert _clearance(scene, k, True, t).min() >= CLEARANCE_MARGIN - 1e-9  # the schedule passes
        # the largest fitting blend: the next larger one does not fit
        l = scene.schedule.shapes[k, 1]
        lam = (NOMINAL_SHAPE[0] - l[0]) / (NOMINAL_SHAPE[0] - COLUMN_SHAPE[0])
        np.testing.assert_allclose(l, blend_shape(lam), atol=1e-12)
        j = round(lam * 100)
        assert j >= 1 and 2 * (half[j - 1] + ROBOT_RADIUS + CLEARANCE_MARGIN) > width
        times = scene.schedule.times[k]
        assert times[0] > TRANSITION / 2 and times[1] + TRANSITION / 2 < SCENE_DURATIONS["corridor"]
    np.testing.assert_array_equal(scene.schedule.transition, TRANSITION)


# ------------------------------------------------------------------------------ gap


def _gap_geometry(scene: Scene, k: int) -> tuple[float, float, float]:
    """(s_w, g, o) of formation k's wall, recovered from its segments."""
    along, lat = _path_coords(scene.obstacles[k].segments.reshape(-1, 2, 2), scene.plan, k)
    np.testing.assert_allclose(along, along[0, 0], atol=1e-12)  # one wall across the path
    edges = np.sort(lat.ravel())
    np.testing.assert_allclose(edges[[0, 3]], [-6, 6], atol=1e-12)
    return float(along[0, 0]), float(edges[2] - edges[1]), float((edges[1] + edges[2]) / 2)


def test_gap() -> None:
    scene, t = _batch("gap", 96), _grid("gap")
    wide_central = blocked = 0
    for k in range(96):
        s_w, g, o = _gap_geometry(scene, k)
        assert 5 <= s_w <= 8 and -1 <= o <= 1
        assert 0.46 + 0.1 - 1e-12 <= g <= 1.6 + 1e-12  # a column (0.46 m) fits every gap
        nominal = _clearance(scene, k, False, t).min()
        # the straight nominal path (robots at lateral 0, +-0.5) is free iff the opening holds
        # [-0.65, 0.65]; 0.02 m of slack for the 0.1 s grid
        spare = min(o + g / 2 - 0.65, -0.65 - (o - g / 2))
        if spare < -0.02:
            assert nominal < 0
            blocked += 1
        elif spare > 0.02:
            assert nominal > 0
        # with the same opening moved onto the path: the nominal triangle passes iff g > 1.3 m,
        # the schedule always, with the margin
        d, left = _frame(scene.plan, k)
        central = scene.obstacles[k].translated(-o * left)
        if abs(g - 1.3) > 0.04:
            assert (_clearance(scene, k, False, t, central).min() > 0) == (g > 1.3)
            wide_central += g > 1.3
        assert _clearance(scene, k, True, t, central).min() >= CLEARANCE_MARGIN - 1e-9
        # and the column fits the opening
        assert 2 * (_half_width(np.array([1.0]))[0] + ROBOT_RADIUS + CLEARANCE_MARGIN) <= g + 1e-12
        if g >= 1.4:  # the nominal triangle fits: no shape change
            assert np.all(np.isinf(scene.schedule.times[k]))
    assert blocked > 30 and wide_central > 2


# ------------------------------------------------------------------------------ obstacle field


def test_obstacle_field() -> None:
    scene, t = _batch("obstacle_field", 96), _grid("obstacle_field")
    counts = []
    blend = blend_shape(0.5)
    for k in range(96):
        c = scene.obstacles[k].circles
        counts.append(len(c))
        assert 1 <= len(c) <= 6 and len(scene.obstacles[k].segments) == 0
        along, lat = _path_coords(c[:, :2], scene.plan, k)
        assert np.all((along >= 4) & (along <= 10) & (np.abs(lat) <= 2.5))
        assert np.all((c[:, 2] >= 0.2) & (c[:, 2] <= 0.5))
        assert abs(lat[0]) <= 0.3  # the first circle sits on the path ...
        assert _clearance(scene, k, False, t, Obstacles(circles=c[:1])).min() < 0  # ... and is hit
        assert _clearance(scene, k, True, t, Obstacles(circles=c[:1])).min() < 0  # shrinking won't help
        i, j = np.triu_indices(len(c), 1)
        gaps = np.hypot(*(c[i, :2] - c[j, :2]).T) - c[i, 2] - c[j, 2]
        assert np.all(gaps >= 1.5 - 1e-12)
        # the schedule is blend 0.5 whenever a robot footprint is within 1 m of the box
        x = _robots(scene.plan, k, t, scene.schedule)
        s, _ = _path_coords(x, scene.plan, k)
        near = (s.max(axis=1) + ROBOT_RADIUS >= 3) & (s.min(axis=1) - ROBOT_RADIUS <= 11)
        shape = scene.schedule.select(np.full(t.size, k))(t)[0]
        np.testing.assert_allclose(shape[near], np.broadcast_to(blend, (near.sum(), 3)), atol=1e-12)
        np.testing.assert_allclose(shape[[0, -1]], np.tile(NOMINAL_SHAPE, (2, 1)), atol=1e-12)
    assert np.mean(np.array(counts) >= 3) > 0.9 and max(counts) >= 5


# ------------------------------------------------------------------------------ paper


def test_paper_obstacles() -> None:
    scene = _batch("paper_obstacles", 3, first=11, episode=5)
    other = _batch("paper_obstacles", 3, first=0)
    assert all(o == p for o, p in zip(scene.obstacles, other.obstacles, strict=True))
    paper = paper_schedule(3)
    for f in ("times", "shapes", "transition"):
        np.testing.assert_array_equal(getattr(scene.schedule, f), getattr(paper, f))
    reference = paper_plan(3)
    for f in ("offset", "velocity", "amplitude", "frequency", "phase"):
        np.testing.assert_array_equal(getattr(scene.plan.path, f), getattr(reference.path, f))
    t = np.round(np.arange(0, 601) * 0.1, 10)
    obs = scene.obstacles[0]
    assert len(obs.circles) >= 4 and len(obs.segments) == 0
    # the paper's plan (its own schedule) keeps ROBOT_RADIUS + 0.15 m from every circle ...
    x_paper = inverse(reference.select([0])(t)[0]).reshape(-1, 3, 2)
    assert obs.clearance(x_paper, ROBOT_RADIUS).min() >= 0.15
    assert _clearance(scene, 0, True, t).min() >= 0.15
    # ... while the nominal shape collides with each of them
    x_nominal = _robots(scene.plan, 0, t)
    for circle in obs.circles:
        assert Obstacles(circles=[circle]).clearance(x_nominal, ROBOT_RADIUS).min() < 0
    # beside the path while the paper narrows (19..41 s), on both sides
    q = reference.select([0])(t)[0]
    side = []
    for cx, cy, _ in obs.circles:
        i = np.argmin(np.hypot(q[:, 0] - cx, q[:, 1] - cy))
        assert 19 <= t[i] <= 41
        side.append(np.sign(np.sin(q[i, 2]) * (cy - q[i, 1]) - np.cos(q[i, 2]) * (cx - q[i, 0])))
    assert set(side) == {-1.0, 1.0}


# ------------------------------------------------------------------------------ durations


@pytest.mark.parametrize("name", RANDOM)
def test_durations_leave_the_obstacles_behind(name: str) -> None:
    scene = _batch(name, 200)
    end = np.array([SCENE_DURATIONS[name]])
    for k in range(200):
        obs = scene.obstacles[k]
        points = np.concatenate([obs.segments.reshape(-1, 2), obs.circles[:, :2]])
        reach = np.concatenate([np.zeros(2 * len(obs.segments)), obs.circles[:, 2]])
        far = (_path_coords(points, scene.plan, k)[0] + reach).max()
        for schedule in (None, scene.schedule):
            rear = _path_coords(_robots(scene.plan, k, end, schedule), scene.plan, k)[0].min() - ROBOT_RADIUS
            assert rear >= far + 3.0
        # the schedule is back to the nominal shape before the end
        assert np.all(scene.schedule.times[k][np.isfinite(scene.schedule.times[k])]
                      + TRANSITION / 2 <= end[0])


def test_paper_duration() -> None:
    scene = _batch("paper_obstacles", 1)
    centroid = scene.plan(SCENE_DURATIONS["paper_obstacles"])[0][0, :2]
    assert SCENE_DURATIONS["paper_obstacles"] == 60.0
    assert scene.obstacles[0].distance(centroid) >= 3.0


def test_fitting_blend() -> None:
    half = _half_width(np.linspace(0, 1, 101))
    need = 2 * (half + ROBOT_RADIUS + CLEARANCE_MARGIN)
    widths = np.array([0.3, 0.56, 0.7, 1.0, 1.3, 1.4, 2.0])
    k = fitting_blend(widths)
    for w, j in zip(widths, k, strict=True):
        if need[-1] > w:
            assert j == 100
        else:
            assert need[j] <= w + 1e-12 and (j == 0 or need[j - 1] > w)
    assert k[-1] == 0 and k[0] == 100
