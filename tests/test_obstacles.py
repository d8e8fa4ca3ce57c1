"""Obstacle geometry against independent truth: dense sampling of each obstacle's boundary
for distances, finite differences for the normal, points along the ray for ray casts,
brute force one obstacle at a time for the K nearest, and rigid motions (a distance does
not change when the world moves)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from formation_env.errors import ConfigError, InputError
from formation_env.obstacles import CIRCLE, NO_OBSTACLE, SEGMENT, Obstacles

# micrometre resolution: metres with 1e-191 in them would only test the underflow of x * x
coord = st.floats(-10, 10, allow_nan=False).map(lambda v: round(v, 6))
radius = st.floats(0.05, 3.0).map(lambda v: round(v, 6))
point = st.tuples(coord, coord)
circle = st.tuples(coord, coord, radius)
segment = st.tuples(coord, coord, coord, coord).filter(lambda s: np.hypot(s[2] - s[0], s[3] - s[1]) > 0.05)


def _boundary(obs: Obstacles, n: int = 20001) -> np.ndarray:
    """Dense points on every obstacle's boundary (M * n, 2)."""
    t = np.linspace(0.0, 1.0, n)
    angle = 2 * np.pi * t
    parts = [np.c_[cx + r * np.cos(angle), cy + r * np.sin(angle)] for cx, cy, r in obs.circles]
    parts += [np.c_[ax + t * (bx - ax), ay + t * (by - ay)] for ax, ay, bx, by in obs.segments]
    return np.concatenate(parts)


def _spacing(obs: Obstacles, n: int = 20001) -> float:
    walls = obs.segments[:, 2:] - obs.segments[:, :2]
    lengths = [2 * np.pi * r for r in obs.circles[:, 2]] + list(np.hypot(*walls.T))
    return max(lengths) / (n - 1)


@settings(max_examples=150, deadline=None)
@given(st.lists(circle, max_size=3), st.lists(segment, max_size=3), point)
def test_distance_is_the_nearest_boundary_point(circles, segments, p):
    assume(circles or segments)
    obs = Obstacles(circles, segments)
    d = float(obs.distance(p))
    sampled = np.hypot(*(_boundary(obs) - p).T).min()
    inside = any(np.hypot(p[0] - cx, p[1] - cy) < r for cx, cy, r in circles)
    if not inside:  # outside every circle: the distance is the gap to the nearest boundary
        assert d == pytest.approx(sampled, abs=_spacing(obs))
        assert d >= 0.0
    else:
        assert d < 0.0  # inside some circle


single_obstacle = st.one_of(circle.map(lambda c: Obstacles(circles=[c])),
                            segment.map(lambda s: Obstacles(segments=[s])))


@settings(max_examples=150, deadline=None)
@given(single_obstacle, point)
def test_the_normal_is_the_gradient_of_the_distance(obs, p):
    d, normal, _, _ = obs.nearest(p)
    assume(abs(d) > 1e-2)  # off the boundary; a circle's centre or a wall's end is a kink only at d = 0
    if obs.circles.size:
        assume(np.hypot(p[0] - obs.circles[0, 0], p[1] - obs.circles[0, 1]) > 1e-2)
    h = 1e-6
    x = np.asarray(p)
    fd = [(obs.distance(x + h * np.asarray(e)) - obs.distance(x - h * np.asarray(e))) / (2 * h)
          for e in ((1.0, 0.0), (0.0, 1.0))]
    np.testing.assert_allclose(normal, fd, atol=1e-5)
    assert np.linalg.norm(normal) == pytest.approx(1.0)


@settings(max_examples=150, deadline=None)
@given(st.lists(circle, max_size=3), st.lists(segment, max_size=3), point, st.floats(-np.pi, np.pi))
def test_a_ray_stops_at_its_first_obstacle(circles, segments, p, psi):
    assume(circles or segments)
    obs = Obstacles(circles, segments)
    cap = 30.0
    s = float(obs.lidar([p[0], p[1], psi], 1, cap)[0])
    u = np.array([np.cos(psi), np.sin(psi)])
    if obs.distance(p) <= 0.0:  # the sensor is in (or on) an obstacle
        assert s == 0.0
        return
    before = np.asarray(p) + np.linspace(0.0, s, 400)[:-1, None] * u
    assert (obs.distance(before) > -1e-9).all()  # nothing hit earlier
    if s < cap:  # a hit: the end point is on an obstacle's boundary
        assert abs(float(obs.distance(np.asarray(p) + s * u))) < 1e-7 * max(1.0, s)


def test_ray_casts_in_the_cases_with_closed_forms():
    wall = Obstacles(segments=[[2.0, -1.0, 2.0, 1.0]])
    assert wall.lidar([0.0, 0.0, 0.0], 1, 10.0)[0] == pytest.approx(2.0)  # straight ahead
    assert wall.lidar([0.0, 0.0, np.pi], 1, 10.0)[0] == 10.0  # behind: the cap
    assert wall.lidar([0.0, 0.0, np.arctan2(1.0, 2.0)], 1, 10.0)[0] == pytest.approx(np.sqrt(5))  # its end
    along = Obstacles(segments=[[2.0, 0.0, 5.0, 0.0]])  # a ray along the wall's line
    assert along.lidar([0.0, 0.0, 0.0], 1, 10.0)[0] == pytest.approx(2.0)
    assert along.lidar([3.0, 0.0, 0.0], 1, 10.0)[0] == 0.0  # on the wall
    assert along.lidar([0.0, 1.0, 0.0], 1, 10.0)[0] == 10.0  # parallel, another line
    disc = Obstacles(circles=[[3.0, 0.0, 1.0]])
    assert disc.lidar([0.0, 0.0, 0.0], 1, 10.0)[0] == pytest.approx(2.0)
    assert disc.lidar([0.0, 1.0, 0.0], 1, 10.0)[0] == pytest.approx(3.0)  # tangent
    assert disc.lidar([3.0, 0.5, 0.0], 1, 10.0)[0] == 0.0  # inside
    # four rays over the full circle start at the heading: ahead, left, behind, right
    ring = disc.lidar([0.0, 0.0, 0.0], 4, 10.0)
    np.testing.assert_allclose(ring, [2.0, 10.0, 10.0, 10.0])
    np.testing.assert_allclose(Obstacles.ray_angles(3, np.pi), [-np.pi / 2, 0.0, np.pi / 2])


@settings(max_examples=100, deadline=None)
@given(st.lists(circle, max_size=4), st.lists(segment, max_size=4), point, st.floats(-np.pi, np.pi),
       st.integers(1, 6))
def test_the_k_nearest_are_the_brute_force_sort(circles, segments, p, psi, k):
    obs = Obstacles(circles, segments)
    rel, dist, mask = obs.nearest_k([p[0], p[1], psi], k)
    single = [Obstacles(circles=[c]) for c in circles] + [Obstacles(segments=[s]) for s in segments]
    each = np.array([float(o.distance(p)) for o in single])
    m = min(k, len(single))
    assert mask.tolist() == [True] * m + [False] * (k - m)
    np.testing.assert_allclose(dist[:m], np.sort(each)[:m], atol=1e-12)
    np.testing.assert_array_equal(rel[m:], 0.0)
    # each reported point, back in the world frame, lies on the boundary of an obstacle at that distance
    c, s = np.cos(psi), np.sin(psi)
    world = np.asarray(p) + rel[:m] @ np.array([[c, s], [-s, c]])
    for j in range(m):
        on = [abs(float(o.distance(world[j]))) for o in single]
        assert min(on) < 1e-7 * max(1.0, abs(dist[j]))
        assert np.hypot(*(world[j] - p)) == pytest.approx(abs(dist[j]), abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(st.lists(circle, min_size=1, max_size=3), st.lists(segment, max_size=3), st.lists(point, min_size=1,
       max_size=5), st.floats(-np.pi, np.pi), point)
def test_distances_do_not_change_when_the_world_moves(circles, segments, pts, angle, offset):
    obs = Obstacles(circles, segments)
    pts = np.asarray(pts)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    moved = obs.rotated(angle).translated(offset)
    np.testing.assert_allclose(moved.distance(pts @ rot.T + offset), obs.distance(pts), atol=1e-9)
    back = moved.translated(-np.asarray(offset)).rotated(-angle)  # the round trip
    np.testing.assert_allclose(back.circles, obs.circles, atol=1e-9)
    np.testing.assert_allclose(back.segments, obs.segments, atol=1e-9)


def test_kinds_indices_and_batch_shapes():
    obs = Obstacles(circles=[[0.0, 0.0, 1.0], [10.0, 0.0, 1.0]], segments=[[0.0, 5.0, 1.0, 5.0]])
    d, normal, kind, index = obs.nearest([[[9.0, 0.5], [0.5, 4.0]]])  # (1, 2, 2)
    assert d.shape == (1, 2) and normal.shape == (1, 2, 2)
    assert kind.tolist() == [[CIRCLE, SEGMENT]] and index.tolist() == [[1, 0]]
    np.testing.assert_allclose(normal[0, 1], [0.0, -1.0])  # below the wall: pushed down
    assert obs.clearance([2.5, 0.0], radius=0.5) == pytest.approx(1.0)
    assert obs.lidar(np.zeros((2, 4, 3)), 8, 5.0).shape == (2, 4, 8)
    assert obs.nearest_k(np.zeros((2, 3)), 5)[0].shape == (2, 5, 2)
    # the centre of a circle: distance -r, some unit normal
    d0, n0, _, _ = Obstacles(circles=[[1.0, 1.0, 0.5]]).nearest([1.0, 1.0])
    assert d0 == -0.5 and np.linalg.norm(n0) == 1.0


def test_no_obstacles():
    none = Obstacles()
    assert len(none) == 0 and repr(none) == "Obstacles(0 circles, 0 segments)"
    d, _, kind, index = none.nearest([[0.0, 0.0]])
    assert d[0] == np.inf and kind[0] == NO_OBSTACLE and index[0] == -1
    assert none.lidar([0.0, 0.0, 0.0], 3, 4.0).tolist() == [4.0, 4.0, 4.0]
    assert not none.nearest_k([0.0, 0.0, 0.0], 2)[2].any()


def test_data_round_trip_and_immutability():
    obs = Obstacles(circles=[[1.0, 2.0, 0.5]], segments=[[0.0, 0.0, 1.0, 0.0]])
    assert Obstacles.from_dict(obs.to_dict()) == obs
    assert Obstacles.from_dict({"circles": [[1.0, 2.0, 0.5]]}) == Obstacles(circles=[[1.0, 2.0, 0.5]])
    with pytest.raises(ValueError, match="read-only"):
        obs.circles[0, 0] = 3.0


@pytest.mark.parametrize("kwargs, message", [
    ({"circles": [[0.0, 0.0, 0.0]]}, "radius must be >= 1e-06 m, got 0.0 \\(row 0\\)"),
    ({"circles": [[0.0, 0.0, -1.0]]}, "radius must be >= "),
    ({"circles": [[0.0, np.nan, 1.0]]}, "circles contains NaN or inf"),
    ({"circles": [[0.0, 1.0]]}, "circles must have shape \\(M, 3\\), got \\(1, 2\\)"),
    ({"segments": [[1.0, 1.0, 1.0, 1.0]]}, "a wall must be >= 1e-06 m long, row 0"),
    ({"segments": [0.0, 0.0, 1.0, 1.0]}, "segments must have shape \\(M, 4\\), got \\(4,\\)"),
    ({"segments": "wall"}, "segments must be numeric"),
])
def test_bad_obstacles_are_refused_in_one_line(kwargs, message):
    with pytest.raises(ConfigError, match=message) as info:
        Obstacles(**kwargs)
    assert "\n" not in str(info.value)


def test_bad_queries_are_refused_in_one_line():
    obs = Obstacles(circles=[[0.0, 0.0, 1.0]])
    with pytest.raises(InputError, match="points must have shape \\(\\.\\.\\., 2\\)"):
        obs.distance([1.0, 2.0, 3.0])
    with pytest.raises(InputError, match="poses contains NaN"):
        obs.lidar([0.0, np.nan, 0.0], 4, 1.0)
    with pytest.raises(ConfigError, match="num_rays"):
        obs.lidar([0.0, 0.0, 0.0], 0, 1.0)
    with pytest.raises(ConfigError, match="max_range"):
        obs.lidar([0.0, 0.0, 0.0], 4, 0.0)
    with pytest.raises(ConfigError, match="fov must be <= 2 pi"):
        obs.lidar([0.0, 0.0, 0.0], 4, 1.0, fov=7.0)
    with pytest.raises(ConfigError, match="radius"):
        obs.clearance([2.0, 0.0], radius=-1.0)
    with pytest.raises(ConfigError, match="unknown key\\(s\\) \\['circle'\\]"):
        Obstacles.from_dict({"circle": []})
