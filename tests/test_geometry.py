"""Formation geometry against independent truth: eq. 5 written out literally, round trips,
central finite differences, and J J^-1 = I."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation_env import geometry as g
from formation_env.errors import DegenerateFormationError, InputError

finite = st.floats(-50, 50, allow_nan=False)
shapes = st.tuples(
    finite, finite, st.floats(-np.pi, np.pi - 1e-9),
    st.floats(0.2, 5.0), st.floats(0.2, 5.0), st.floats(0.15, np.pi - 0.15),
)


def eq5_literal(q):
    """Eq. 5 exactly as printed, with r_F, h_F and alpha from their arccos definitions."""
    xF, yF, psi, p, qq, b = q
    r = np.sqrt(p * p + qq * qq - 2 * p * qq * np.cos(b))
    h = np.sqrt(0.5 * (p * p + qq * qq - 0.5 * r * r))
    al = np.arccos((p * p + h * h - 0.25 * r * r) / (2 * p * h))
    x1, y1 = xF + 2 / 3 * h * np.sin(psi), yF + 2 / 3 * h * np.cos(psi)
    return np.array([x1, y1, x1 - p * np.sin(al + psi), y1 - p * np.cos(al + psi),
                     x1 + qq * np.sin(b - al - psi), y1 - qq * np.cos(b - al - psi)])


def eq34_literal(x):
    """Eqs. 3-4 as printed (arctan of the ratio resolved to its quadrant, arccos for beta)."""
    x1, y1, x2, y2, x3, y3 = x
    psi = np.arctan2(2 / 3 * x1 - (x2 + x3) / 3, 2 / 3 * y1 - (y2 + y3) / 3)
    p, qq = np.hypot(x1 - x2, y1 - y2), np.hypot(x1 - x3, y1 - y3)
    r = np.hypot(x2 - x3, y2 - y3)
    return np.array([(x1 + x2 + x3) / 3, (y1 + y2 + y3) / 3, psi, p, qq,
                     np.arccos((p * p + qq * qq - r * r) / (2 * p * qq))])


def central_difference(f, z, eps=1e-6):
    return np.stack([(f(z + eps * e) - f(z - eps * e)) / (2 * eps) for e in np.eye(z.size)], -1)


@settings(max_examples=200, deadline=None)
@given(shapes)
def test_inverse_matches_eq5_and_round_trips(q):
    q = np.array(q)
    x = g.inverse(q)
    np.testing.assert_allclose(x, eq5_literal(q), atol=1e-9)
    assert g.orientation(x) == 1  # the paper's vertex ordering is counter-clockwise
    back = g.forward(x)
    np.testing.assert_allclose(back[[0, 1, 3, 4, 5]], q[[0, 1, 3, 4, 5]], atol=1e-9)
    assert abs(g.wrap_angle(back[2] - q[2])) < 1e-9
    ours, literal = g.forward(x), eq34_literal(x)
    np.testing.assert_allclose(ours[[0, 1, 3, 4, 5]], literal[[0, 1, 3, 4, 5]], atol=1e-8)
    assert abs(g.wrap_angle(ours[2] - literal[2])) < 1e-8  # +-pi are the same heading


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=6, max_size=6))
def test_forward_inverse_round_trip_on_positions(xs):
    x = np.array(xs)
    if g.degenerate_mask(x) or abs(np.sin(g.forward(x, check=False)[5])) < 0.05:
        return  # nearly collinear: the round trip is ill-conditioned, tested separately
    if g.orientation(x) < 0:
        x = x[[0, 1, 4, 5, 2, 3]]  # swap R2 and R3: the paper's ordering
    np.testing.assert_allclose(g.inverse(g.forward(x)), x, atol=1e-7)


def test_clockwise_triangle_comes_back_mirrored():
    x = g.inverse(np.array([0.0, 0.0, 0.3, 1.0, 1.5, 0.8]))
    cw = x[[0, 1, 4, 5, 2, 3]]
    assert g.orientation(cw) == -1
    np.testing.assert_allclose(g.forward(cw)[3:], [1.5, 1.0, 0.8])  # p and q swap


@settings(max_examples=100, deadline=None)
@given(shapes)
def test_jacobians_match_finite_differences_and_each_other(q):
    q = np.array(q)
    x = g.inverse(q)
    J = g.jacobian(x)

    def fwd(z):
        out = g.forward(z)
        out[2] = g.wrap_angle(out[2] - q[2])  # difference psi across the wrap
        return out

    np.testing.assert_allclose(J, central_difference(fwd, x), atol=1e-5 * (1 + np.abs(J).max()))
    Ji = g.inverse_jacobian(q)
    np.testing.assert_allclose(Ji, central_difference(g.inverse, q), atol=1e-5 * (1 + np.abs(Ji).max()))
    np.testing.assert_allclose(J @ Ji, np.eye(6), atol=1e-8 * np.abs(J).max() * np.abs(Ji).max())


def test_batched_over_leading_axes_equals_loop():
    rng = np.random.default_rng(0)
    q = np.column_stack([rng.normal(size=(4, 5, 2)).reshape(20, 2), rng.uniform(-3, 3, 20),
                         rng.uniform(0.5, 2, (20, 2)), rng.uniform(0.3, 2.8, 20)]).reshape(4, 5, 6)
    x = g.inverse(q)
    assert x.shape == (4, 5, 6) and g.jacobian(x).shape == (4, 5, 6, 6)
    for i in range(4):
        for j in range(5):
            np.testing.assert_array_equal(x[i, j], g.inverse(q[i, j]))
            np.testing.assert_array_equal(g.inverse_jacobian(q)[i, j], g.inverse_jacobian(q[i, j]))


def test_wrap_angle_range_and_identity():
    a = np.linspace(-20, 20, 1001)
    w = g.wrap_angle(a)
    assert np.all((w >= -np.pi) & (w < np.pi))
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)


def test_heading_wraps_across_pi():
    for psi in (np.pi - 1e-6, -np.pi + 1e-6, np.pi):
        back = g.forward(g.inverse(np.array([0, 0, psi, 1, 1, np.pi / 3])))[2]
        assert abs(g.wrap_angle(back - psi)) < 1e-9


@pytest.mark.parametrize(
    "x, what",
    [
        ([0, 0, 0, 0, 1, 1], "coincident"),
        ([0, 0, 1, 0, 2, 0], "collinear"),
        ([0, 0, 1, 1, 2, 2 + 1e-12], "collinear"),
    ],
)
def test_degenerate_positions_raise_or_flag(x, what):
    x = np.array(x, dtype=float)
    assert g.degenerate_mask(x)
    with pytest.raises(DegenerateFormationError, match="collinear"):
        g.forward(x)
    with pytest.raises(DegenerateFormationError):
        g.jacobian(x)
    assert np.all(np.isfinite(g.forward(x, check=False)))
    assert np.all(np.isfinite(g.jacobian(x, check=False)))


def test_collinear_beta_is_exact_not_nan():
    # arccos((p^2 + q^2 - r^2) / 2pq) leaves [-1, 1] by round-off here; atan2 does not
    x = np.array([0.1, 0.1, 0.1 + 3e-1, 0.1 + 3e-1, 0.1 - 7e-1, 0.1 - 7e-1])
    beta = g.forward(x, check=False)[5]
    assert beta == pytest.approx(np.pi)


@pytest.mark.parametrize(
    "shape", [(0.0, 1.0, 1.0), (1.0, -1.0, 1.0), (1.0, 1.0, 0.0), (1.0, 1.0, np.pi), (1, 1, 4.0)]
)
def test_infeasible_shapes_raise(shape):
    q = np.array([0, 0, 0, *shape], dtype=float)
    with pytest.raises(DegenerateFormationError, match="infeasible shape"):
        g.inverse(q)
    with pytest.raises(DegenerateFormationError):
        g.inverse_jacobian(q)
    assert np.all(np.isfinite(g.inverse(q, check=False)))


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((2, 7)), [0, 0, 0, 1, 1, np.nan], "abc"])
def test_bad_input_raises_clear_error(bad):
    with pytest.raises(InputError, match="x \\(robot positions\\)|must be numeric"):
        g.forward(bad)
    with pytest.raises(InputError, match="q \\(formation pose and shape\\)|must be numeric"):
        g.inverse(bad)
