"""The R-robot formation (formation_env.geometry.cluster): R = 3 is the paper's triangle bit
for bit; for R = 4..12 round trips, J J^-1 = I, both Jacobians against central finite
differences, det J = det J3; the frame convention; degeneracy and input errors; the shape
families."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from formation_env import geometry as g
from formation_env.errors import ConfigError, DegenerateFormationError, InputError
from formation_env.geometry import cluster, triangle


def rounded(lo, hi):
    """Floats in [lo, hi] rounded to 1e-6 (no denormals, no 1e-300 edge cases)."""
    return st.floats(lo, hi, allow_nan=False).map(lambda v: round(v, 6))


def _sides_ok(x6):
    """A well-conditioned leading triangle: sides and median > 0.3 m, |sin betaF| > 0.1."""
    p1, p2, p3 = x6[0:2], x6[2:4], x6[4:6]
    d2, d3 = p2 - p1, p3 - p1
    p, q, r = np.linalg.norm(d2), np.linalg.norm(d3), np.linalg.norm(p3 - p2)
    median = np.linalg.norm(p1 - (p1 + p2 + p3) / 3)
    return min(p, q, r, median) > 0.3 and abs(d2[0] * d3[1] - d2[1] * d3[0]) > 0.1 * p * q


@st.composite
def positions(draw, min_robots=4, max_robots=12):
    """x (2R,) with a counter-clockwise, well-conditioned leading triangle."""
    R = draw(st.integers(min_robots, max_robots))
    x = np.array(draw(st.lists(rounded(-10, 10), min_size=2 * R, max_size=2 * R)))
    assume(_sides_ok(x[:6]))
    if triangle.orientation(x[:6]) < 0:  # the paper's ordering: swap R2 and R3
        x[[2, 3, 4, 5]] = x[[4, 5, 2, 3]]
    return x


@st.composite
def coordinates(draw, min_robots=4, max_robots=12):
    """q (2R,): any pose, a proper leading shape, followers within 10 m."""
    R = draw(st.integers(min_robots, max_robots))
    pose = [draw(rounded(-20, 20)), draw(rounded(-20, 20)), draw(rounded(-np.pi, np.pi - 1e-6))]
    shape = [draw(rounded(0.3, 5.0)), draw(rounded(0.3, 5.0)), draw(rounded(0.15, np.pi - 0.15))]
    d = draw(st.lists(rounded(-10, 10), min_size=2 * R - 6, max_size=2 * R - 6))
    return np.array(pose + shape + d)


def assert_q_close(a, b, atol):
    """q's agree, psiF compared modulo 2 pi."""
    np.testing.assert_allclose(np.delete(a, 2, -1), np.delete(b, 2, -1), atol=atol, rtol=0)
    assert np.all(np.abs(g.wrap_angle(a[..., 2] - b[..., 2])) < atol)


def central_difference(f, z, eps=1e-6, wrap_index=None):
    cols = []
    for e in np.eye(z.size):
        diff = f(z + eps * e) - f(z - eps * e)
        if wrap_index is not None:
            diff[wrap_index] = g.wrap_angle(diff[wrap_index])
        cols.append(diff / (2 * eps))
    return np.stack(cols, -1)


# ------------------------------------------------------------------------- R = 3: the paper's
def test_three_robots_are_the_paper_triangle_bit_for_bit():
    rng = np.random.default_rng(3)
    x = rng.uniform(-5, 5, size=(4, 5, 6))  # either orientation
    assert not triangle.degenerate_mask(x).any()
    q = triangle.forward(x)
    assert g.num_robots(x) == 3
    assert np.array_equal(cluster.forward_n(x), q)
    assert np.array_equal(cluster.inverse_n(q), triangle.inverse(q))
    assert np.array_equal(cluster.jacobian_n(x), triangle.jacobian(x))
    assert np.array_equal(cluster.inverse_jacobian_n(q), triangle.inverse_jacobian(q))


@settings(max_examples=50, deadline=None)
@given(positions(min_robots=4, max_robots=12))
def test_the_first_six_coordinates_are_the_triangles(x):
    q = g.forward_n(x)
    assert np.array_equal(q[:6], triangle.forward(x[:6]))
    assert np.array_equal(g.inverse_n(q)[:6], triangle.inverse(q[:6]))
    assert np.array_equal(g.jacobian_n(x)[:6, :6], triangle.jacobian(x[:6]))
    assert np.array_equal(g.inverse_jacobian_n(q)[:6, :6], triangle.inverse_jacobian(q[:6]))


# ------------------------------------------------------------------------- round trips
@settings(max_examples=200, deadline=None)
@given(positions())
def test_inverse_of_forward_is_the_identity(x):
    q = g.forward_n(x)
    assert q.shape == x.shape and g.num_robots(q) == x.size // 2
    np.testing.assert_allclose(g.inverse_n(q), x, atol=1e-9, rtol=0)


@settings(max_examples=200, deadline=None)
@given(coordinates())
def test_forward_of_inverse_is_the_identity(q):
    x = g.inverse_n(q)
    assert triangle.orientation(x[:6]) == 1
    assert_q_close(g.forward_n(x), q, atol=1e-9)


def test_batched_over_leading_axes():
    rng = np.random.default_rng(7)
    R = 7
    q = np.concatenate([rng.uniform(-3, 3, (2, 3, 3)), rng.uniform(0.5, 2, (2, 3, 2)),
                        rng.uniform(0.3, 2.5, (2, 3, 1)), rng.uniform(-4, 4, (2, 3, 2 * R - 6))], -1)
    x = g.inverse_n(q)
    J, Ji = g.jacobian_n(x), g.inverse_jacobian_n(q)
    assert x.shape == (2, 3, 2 * R) and J.shape == Ji.shape == (2, 3, 2 * R, 2 * R)
    for i in np.ndindex(2, 3):
        np.testing.assert_array_equal(x[i], g.inverse_n(q[i]))
        np.testing.assert_array_equal(g.forward_n(x)[i], g.forward_n(x[i]))
        np.testing.assert_array_equal(J[i], g.jacobian_n(x[i]))
        np.testing.assert_array_equal(Ji[i], g.inverse_jacobian_n(q[i]))


# ------------------------------------------------------------------------- Jacobians
@settings(max_examples=150, deadline=None)
@given(positions())
def test_jacobian_times_inverse_jacobian_is_the_identity_and_det_is_the_triangles(x):
    q = g.forward_n(x)
    J, Ji = g.jacobian_n(x), g.inverse_jacobian_n(q)
    n = x.size
    np.testing.assert_allclose(J @ Ji, np.eye(n), atol=1e-9)
    np.testing.assert_allclose(Ji @ J, np.eye(n), atol=1e-9)
    # block lower-triangular, follower blocks rotations (det 1): det J = det J3
    assert not J[:6, 6:].any() and not Ji[:6, 6:].any()
    for r in range(6, n, 2):
        block = J[r:r + 2, r:r + 2]
        np.testing.assert_allclose(block @ block.T, np.eye(2), atol=1e-12)
        assert not np.delete(J[r:r + 2, 6:], [r - 6, r - 5], -1).any()  # d_k depends on x_k only
    np.testing.assert_allclose(np.linalg.det(J), np.linalg.det(triangle.jacobian(x[:6])), rtol=1e-8)


@settings(max_examples=100, deadline=None)
@given(positions())
def test_jacobian_matches_central_differences(x):
    fd = central_difference(lambda z: g.forward_n(z), x, wrap_index=2)
    np.testing.assert_allclose(g.jacobian_n(x), fd, rtol=1e-6, atol=1e-6)


@settings(max_examples=100, deadline=None)
@given(coordinates())
def test_inverse_jacobian_matches_central_differences(q):
    fd = central_difference(lambda z: g.inverse_n(z), q)
    np.testing.assert_allclose(g.inverse_jacobian_n(q), fd, rtol=1e-6, atol=1e-6)


# ------------------------------------------------------------------------- the frame convention
def test_follower_offsets_are_right_and_forward_of_the_heading():
    # psiF = 0: the world's frame, d_k = x_k - c
    x = np.array([0.0, 2.0, -1.0, -1.0, 1.0, -1.0, 0.5, -3.0])  # c = (0, 0), R1 straight ahead
    q = g.forward_n(x)
    np.testing.assert_allclose(q[:3], [0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(q[6:], [0.5, -3.0], atol=1e-15)
    # psiF = pi/2 (heading +x, measured clockwise from +y): right of it is -y
    q = np.array([1.0, 2.0, np.pi / 2, 1.0, 1.0, np.pi / 3, 1.0, 0.0, 0.0, 2.0])
    x = g.inverse_n(q)
    np.testing.assert_allclose(x[6:], [1.0, 1.0, 3.0, 2.0], atol=1e-12)
    # a follower on R2 is on the left (lateral < 0), one on R3 on the right (as in triangle.py)
    q = g.forward_n(np.concatenate([x[:6], x[2:4], x[4:6]]))
    assert q[6] < 0 < q[8]


# ------------------------------------------------------------------------- degeneracy and inputs
def test_collinear_leading_triangle_is_degenerate():
    x = np.array([0.0, 0.0, 1.0, 0.0, 2.0, 0.0, 5.0, 5.0])
    for f in (g.forward_n, g.jacobian_n):
        with pytest.raises(DegenerateFormationError):
            f(x)
        assert np.all(np.isfinite(f(x, check=False)))
    assert g.degenerate_mask(x[:6])
    for shape in ([1.0, 1.0, 0.0], [0.0, 1.0, 1.0], [1.0, 1.0, np.pi]):
        q = np.array([0.0, 0.0, 0.0, *shape, 1.0, 1.0])
        for f in (g.inverse_n, g.inverse_jacobian_n):
            with pytest.raises(DegenerateFormationError):
                f(q)


def test_followers_anywhere_are_not_singular():
    # a follower on a leader, or two followers together: J stays invertible
    x = np.array([0.0, 1.0, -1.0, -0.5, 1.0, -0.5, 0.0, 1.0, 3.0, 3.0, 3.0, 3.0])
    np.testing.assert_allclose(np.linalg.det(g.jacobian_n(x)), np.linalg.det(triangle.jacobian(x[:6])))


X_NAME, Q_NAME = "x (robot positions)", "q (formation pose"


@pytest.mark.parametrize("f, name", [(g.forward_n, X_NAME), (g.jacobian_n, X_NAME), (g.inverse_n, Q_NAME),
                                     (g.inverse_jacobian_n, Q_NAME), (g.num_robots, "x_or_q")])
@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros(7), np.zeros(4), np.zeros((3, 9)), 1.0, "abc",
                                 np.zeros(8) + 1j, [[0.0] * 8, [0.0] * 6]])
def test_bad_inputs_raise_input_error_naming_the_argument(f, name, bad):
    with pytest.raises(InputError) as exc:
        f(bad)
    msg = str(exc.value)
    assert name in msg and "\n" not in msg


@pytest.mark.parametrize("f, name", [(g.forward_n, X_NAME), (g.inverse_n, Q_NAME), (g.jacobian_n, X_NAME),
                                     (g.inverse_jacobian_n, Q_NAME)])
def test_nan_and_inf_raise_input_error(f, name):
    for v in (np.nan, np.inf):
        arr = np.array([0.0, 1.0, -1.0, -0.5, 1.0, 0.5, 2.0, v])
        with pytest.raises(InputError, match=r"NaN or inf") as exc:
            f(arr)
        assert name in str(exc.value)


def test_num_robots():
    assert g.num_robots(np.zeros(6)) == 3
    assert g.num_robots(np.zeros((2, 5, 24))) == 12
    assert g.num_robots(np.full(8, np.nan)) == 4  # only the shape matters


# ------------------------------------------------------------------------- shape families
FAMILIES = {
    "regular_polygon": lambda R: g.regular_polygon(R, 1.5),
    "regular_polygon_spread": lambda R: g.regular_polygon(R, 1.5, spread=True),
    "line_abreast": lambda R: g.line_abreast(R, 0.8),
    "wedge": lambda R: g.wedge(R, 0.7, 0.6),
    "column": lambda R: g.column(R, 0.6),
}


def local_layout(shape):
    """The robots at pose (0, 0, 0): world coordinates are the formation frame's."""
    return g.inverse_n(np.concatenate([[0.0, 0.0, 0.0], shape])).reshape(-1, 2)


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("R", range(3, 13))
def test_families_round_trip_and_are_not_degenerate(family, R):
    shape = FAMILIES[family](R)
    assert shape.shape == (2 * R - 3,)
    assert not g.infeasible_shape_mask(np.concatenate([[0, 0, 0], shape[:3]]))
    assert 0.1 < shape[2] < np.pi - 0.1  # betaF well away from the paper's singularity
    q = np.concatenate([[1.0, -2.0, 0.7], shape])
    x = g.inverse_n(q)
    assert not g.degenerate_mask(x[:6]) and triangle.orientation(x[:6]) == 1
    assert_q_close(g.forward_n(x), q, atol=1e-12)
    assert abs(np.linalg.det(g.jacobian_n(x))) > 1e-3
    # the leading triangle's heading is the family's forward axis: R1 on it, centroid on it
    P = local_layout(shape)
    assert abs(P[0, 0]) < 1e-12 and abs(P[:3, 0].mean()) < 1e-12


@pytest.mark.parametrize("R", range(3, 13))
def test_family_geometry(R):
    P = local_layout(g.regular_polygon(R, 1.5))
    centre = P.mean(0)
    np.testing.assert_allclose(np.linalg.norm(P - centre, axis=1), 1.5, atol=1e-12)
    angles = np.sort(np.arctan2(*(P - centre).T[::-1]))
    np.testing.assert_allclose(np.diff(angles), 2 * np.pi / R, atol=1e-12)

    P = local_layout(g.line_abreast(R, 0.8))
    np.testing.assert_allclose(P[1:, 1], P[1, 1], atol=1e-12)  # all but R1 on one line
    np.testing.assert_allclose(P[0, 1] - P[1, 1], 0.08, atol=1e-12)  # R1 bent ahead by spacing / 10
    np.testing.assert_allclose(np.diff(np.sort(P[:, 0])), 0.8, atol=1e-12)

    P = local_layout(g.wedge(R, 0.7, 0.6))
    n = np.arange(2, R + 1) // 2
    np.testing.assert_allclose(np.linalg.norm(P[1:] - P[0], axis=1), 0.7 * n, atol=1e-12)
    assert np.all(P[1::2, 0] < 0) and np.all(P[2::2, 0] > 0)  # R2, R4, ... left arm
    assert abs(g.wedge(R, 0.7, 0.6)[2] - 1.2) < 1e-12  # betaF = 2 angle

    P = local_layout(g.column(R, 0.6))
    np.testing.assert_allclose(P[3:, 0], P[0, 0], atol=1e-12)  # followers on the axis
    np.testing.assert_allclose(np.diff(P[:, 1]), -0.6, atol=1e-12)
    np.testing.assert_allclose(P[1:3, 0], [-0.06, 0.06], atol=1e-12)


@pytest.mark.parametrize("R", range(3, 25))
def test_spread_polygon_is_the_same_polygon_with_a_well_conditioned_triangle(R):
    near = local_layout(g.regular_polygon(R, 1.5))
    spread = local_layout(g.regular_polygon(R, 1.5, spread=True))
    # the same vertices about the polygon's centre, relabelled (each layout is in its own
    # triangle's frame: the two differ by a shift along the axis)
    key = lambda P: sorted(map(tuple, np.round(P - P.mean(axis=0), 9)))  # noqa: E731
    assert key(near) == key(spread)
    assert abs(spread[0, 0]) < 1e-12 and spread[0, 1] > 0  # R1 ahead on the axis
    # the triangle's centroid-to-R1 distance: the lever arm of its heading (the neighbours'
    # shrinks as 2/3 r (1 - cos(2 pi / R)); the spread one stays near r)
    lever = np.linalg.norm(spread[0] - spread[:3].mean(axis=0))
    assert lever >= 2 / 3 * 1.5 - 1e-12
    if R >= 6:
        assert lever > 0.8 * 1.5 > np.linalg.norm(near[0] - near[:3].mean(axis=0)) * 2
    if R in (3, 4):
        np.testing.assert_array_equal(g.regular_polygon(R, 1.5, spread=True), g.regular_polygon(R, 1.5))


def test_three_robot_polygon_is_equilateral():
    np.testing.assert_allclose(g.regular_polygon(3, 1.0), [np.sqrt(3), np.sqrt(3), np.pi / 3], atol=1e-14)


@pytest.mark.parametrize("call, name", [
    (lambda: g.regular_polygon(2, 1.0), "R (number of robots)"),
    (lambda: g.regular_polygon(4.5, 1.0), "R (number of robots)"),
    (lambda: g.regular_polygon(4, 0.0), "radius"),
    (lambda: g.line_abreast(4, -1.0), "spacing"),
    (lambda: g.line_abreast(4, 1.0, offset=0.0), "offset"),
    (lambda: g.column(4, 1.0, offset=np.nan), "offset"),
    (lambda: g.wedge(4, 1.0, 0.0), "angle"),
    (lambda: g.wedge(4, 1.0, np.pi / 2), "angle"),
])
def test_family_parameters_are_checked(call, name):
    with pytest.raises(ConfigError, match=name.replace("(", r"\(").replace(")", r"\)")):
        call()


def test_nearly_degenerate_families_are_refused():
    with pytest.raises(DegenerateFormationError):
        g.wedge(5, 1.0, 1e-8)
    with pytest.raises(DegenerateFormationError):
        g.column(5, 1.0, offset=1e-8)
