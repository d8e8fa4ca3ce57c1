"""geometry.kernels.sin_cos, the call-free sin and cos of the integrator's headings and the
paths' terms, against libm; and the integrator's use of libm beyond its range."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from formation_env.geometry.kernels import SIN_COS_MAX, sin_cos

#: sin_cos's documented bound on |error| (fdlibm's polynomials, reduction without its tail)
TOLERANCE = 2.3e-16


@given(st.floats(-SIN_COS_MAX, SIN_COS_MAX))
def test_sin_cos_is_libm_to_its_bound(x):
    s, c = sin_cos(x)
    # libm's own error is < 1 ulp of the value; ours is absolute (the tail of pi/2 is dropped)
    assert abs(s - math.sin(x)) <= TOLERANCE + math.ulp(math.sin(x))
    assert abs(c - math.cos(x)) <= TOLERANCE + math.ulp(math.cos(x))


def test_sin_cos_on_a_dense_grid_and_the_quadrant_edges():
    """Every heading the integrator sees (|x| <= pi plus a step), densely, and the points
    where the quadrant changes (k pi/4, k pi/2 and their neighbours): no quadrant mix-up,
    and sin^2 + cos^2 = 1 to rounding."""
    grid = np.linspace(-4.0, 4.0, 200_001)
    edges = np.array([k * math.pi / 4 for k in range(-40, 41)])
    edges = np.concatenate([edges, np.nextafter(edges, np.inf), np.nextafter(edges, -np.inf)])
    xs = np.concatenate([grid, edges, [0.0, -0.0, 5e-324, 1e-300, 123456.789, -987654.321]])
    worst_s = worst_c = worst_norm = 0.0
    for x in xs.tolist():
        s, c = sin_cos(x)
        worst_s = max(worst_s, abs(s - math.sin(x)))
        worst_c = max(worst_c, abs(c - math.cos(x)))
        worst_norm = max(worst_norm, abs(s * s + c * c - 1.0))
    assert worst_s <= TOLERANCE and worst_c <= TOLERANCE
    assert worst_norm <= 4 * 2.0**-53


@pytest.mark.parametrize("x", [math.nan, math.inf, -math.inf])
def test_sin_cos_of_non_finite_is_nan_as_libm(x):
    assert all(math.isnan(v) for v in sin_cos(x))


@pytest.mark.parametrize("heading", [1.0, 2.0e6, -3.0e7])
def test_the_integrator_takes_libm_beyond_sin_cos_range(heading):
    """A robot at rest keeps its heading: the integrator's (cos, sin) out is its first
    stage's, sin_cos's for a wrapped heading, libm's beyond SIN_COS_MAX (to the bit)."""
    from formation_env.robot.kernels import rk4_inplace

    state = np.array([[0.0], [0.0], [heading], [0.0], [0.0]])
    trig = np.empty((2, 1))
    coef = np.array([[4.0, 0.1, 0.2, 3.0, 0.1, 0.2]])
    rk4_inplace(state, np.zeros((1, 2)), np.full((1, 2), 5.0), np.zeros((1, 2)), coef, np.full(1, 0.2),
                0.1, 4, np.array([0.5, 2.0, 2.0, 6.0]), trig)
    libm = (math.cos(heading), math.sin(heading))
    expected = sin_cos(heading)[::-1] if abs(heading) < SIN_COS_MAX else libm
    assert (trig[0, 0], trig[1, 0]) == expected
    assert state[0, 0] == 0.0 and state[1, 0] == 0.0
