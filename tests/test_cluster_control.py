"""The paper's control scheme for R >= 3 robots (issue 15, the numpy baseline): eq. 6 with a
gain per entry of q (2R), J^-1 of geometry.cluster and eq. 2 per robot, the R-robot plan,
and the closed loop of baselines.reproduce.simulate with an R-robot shape."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.paper_config import PaperSettings
from baselines.reproduce import simulate
from formation_env import ConfigError, InputError, geometry
from formation_env.control.law import FormationController, formation_error, robot_velocities
from formation_env.planning import line_plan, paper_plan
from formation_env.planning.cluster import ClusterPlan

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))


def _q(rng: np.random.Generator, robots: int, n: int = 5) -> np.ndarray:
    """n feasible formations of R robots: a proper triangle and followers in a 4 m box."""
    q = np.empty((n, 2 * robots))
    q[:, 0:2] = rng.uniform(-3, 3, (n, 2))
    q[:, 2] = rng.uniform(-np.pi, np.pi, n)
    q[:, 3:5] = rng.uniform(0.5, 2.0, (n, 2))
    q[:, 5] = rng.uniform(0.3, np.pi - 0.3, n)
    q[:, 6:] = rng.uniform(-2, 2, (n, 2 * robots - 6))
    return q


@settings(max_examples=30, deadline=None)
@given(robots=st.integers(4, 12), seed=st.integers(0, 2**31 - 1))
def test_robot_velocities_are_eq_2_of_the_finite_difference_of_k_inverse(robots: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    q, q_dot = _q(rng, robots), rng.normal(size=(5, 2 * robots))
    psi, a = rng.uniform(-np.pi, np.pi, (5, robots)), rng.uniform(0.05, 0.4, robots)
    h = 1e-6
    xd = (geometry.inverse_n(q + h * q_dot, check=False)
          - geometry.inverse_n(q - h * q_dot, check=False)) / (2 * h)
    x_dot, y_dot = xd[:, 0::2], xd[:, 1::2]
    c, s = np.cos(psi), np.sin(psi)
    expected = np.stack([c * x_dot + s * y_dot, (-s * x_dot + c * y_dot) / a], -1)
    np.testing.assert_allclose(robot_velocities(q, q_dot, psi, a), expected, rtol=1e-6, atol=1e-6)


def test_at_r_3_the_layers_are_the_triangles() -> None:
    rng = np.random.default_rng(1)
    q, q_des, q_dot = _q(rng, 4), _q(rng, 4), rng.normal(size=(5, 8))
    ctrl = FormationController((1.1, 1.2, 1.3, 1.4, 1.5, 1.6), follower_kappa=0.7)
    ref = ctrl(q, q_des, q_dot)
    np.testing.assert_array_equal(ref[:, :6], ctrl(q[:, :6], q_des[:, :6], q_dot[:, :6]))
    np.testing.assert_allclose(ref[:, 6:], q_dot[:, 6:] + 0.7 * (q_des[:, 6:] - q[:, 6:]), rtol=0, atol=1e-15)
    err = formation_error(q_des, q)
    np.testing.assert_array_equal(err[:, :6], formation_error(q_des[:, :6], q[:, :6]))
    np.testing.assert_array_equal(err[:, 6:], q_des[:, 6:] - q[:, 6:])  # lengths: not wrapped
    psi, a = rng.uniform(-3, 3, (5, 4)), np.full(4, 0.2)
    v4 = robot_velocities(q, ref, psi, a)  # robots 1-3 do not depend on the followers (J^-1 block)
    np.testing.assert_allclose(v4[:, :3], robot_velocities(q[:, :6], ref[:, :6], psi[:, :3], a[:3]),
                               rtol=1e-12, atol=1e-12)


def test_follower_gains_default_saturate_and_are_checked() -> None:
    q, q_des, zero = np.zeros(8), np.r_[np.zeros(6), 2.0, -3.0], np.zeros(8)
    ref = FormationController((1.0, 1, 1, 0.5, 1, 1))(q, q_des, zero)
    np.testing.assert_array_equal(ref[6:], [1.0, -1.5])  # pF's gain
    sat = FormationController((1.0,) * 6, saturation=(9, 9, 9, 0.25, 9, 9))(q, q_des, zero)
    np.testing.assert_array_equal(sat[6:], [0.25, -0.25])
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(ConfigError, match="follower_kappa"):
            FormationController(follower_kappa=bad)
    with pytest.raises(InputError, match="2R >= 6"):
        formation_error(np.zeros(7), np.zeros(7))


def test_cluster_plan_is_the_triangles_plan_and_the_followers_held() -> None:
    plan = paper_plan(2)
    d = np.array([[0.0, -1.5], [1.0, -1.0]])
    cp = ClusterPlan(plan, d)
    t = np.array([3.0, 20.0])
    q, rate = cp(t)
    q3, rate3 = plan(t)
    assert cp.num_robots == 5 and q.shape == (2, 10)
    np.testing.assert_array_equal(q[:, :6], q3)
    np.testing.assert_array_equal(rate[:, :6], rate3)
    np.testing.assert_array_equal(q[:, 6:], np.tile(d.reshape(-1), (2, 1)))
    np.testing.assert_array_equal(rate[:, 6:], 0.0)
    with pytest.raises(ConfigError, match="coincide"):  # on robot 1 (the triangle's front)
        ClusterPlan(paper_plan(1), [[0.0, np.sqrt(3) / 3]])
    with pytest.raises(ConfigError, match="shape"):
        ClusterPlan(plan, np.zeros((2, 3)))
    with pytest.raises(ConfigError, match="NaN|inf"):
        ClusterPlan(plan, [[np.nan, 1.0]])


@pytest.mark.parametrize("robots", [3, 4, 6, 9])
def test_a_constant_polygon_plan_places_robots_a_side_apart(robots: int) -> None:
    side = 0.8
    shape = geometry.regular_polygon(robots, side / (2 * np.sin(np.pi / robots)))
    cp = ClusterPlan.constant(line_plan(1), shape)
    x = geometry.inverse_n(cp(0.0)[0]).reshape(robots, 2)
    centre = x.mean(0)  # neighbours round the polygon: sorted by angle about its centre
    order = np.argsort(np.arctan2(*(x - centre).T[::-1]))
    gaps = np.linalg.norm(x[order] - np.roll(x[order], -1, axis=0), axis=1)
    np.testing.assert_allclose(gaps, side, rtol=1e-12)


def test_the_triangle_of_an_r_robot_loop_moves_as_without_followers() -> None:
    """Each robot's dynamics and compensation are its own and J^-1 is block-triangular, so
    robots 1-3 of a 4-robot run follow the 3-robot run with the same triangle (to rounding)."""
    s = PaperSettings()
    tri = geometry.regular_polygon(3, 1.0 / np.sqrt(3))
    four = np.r_[tri, 0.0, -1.2]  # a follower 1.2 m behind the centroid
    for method in ("none", "adaptive"):
        r3, r4 = simulate(method, s, tri), simulate(method, s, four)
        np.testing.assert_allclose(r4.positions[:, :6], r3.positions, rtol=0, atol=1e-8)
        np.testing.assert_allclose(r4.q[:, :6], r3.q, rtol=0, atol=1e-8)
        assert r4.q.shape[1] == 8 and r4.v.shape[1:] == (4, 2)
        follower = np.linalg.norm(r4.positions[:, 6:] - geometry.inverse_n(r4.q_des)[:, 6:], axis=1)
        assert follower[-100:].max() < 0.05  # it keeps its place, as the triangle its own


def test_the_robots_benchmark_runs(tmp_path: Path) -> None:
    import robots_baseline

    out = tmp_path / "r.json"
    robots_baseline.main(["--robots", "3", "5", "--side", "1.0", "--json", str(out)])
    rows = json.loads(out.read_text())["rows"]
    assert [(r["robots"], r["method"]) for r in rows] == [(3, "none"), (3, "fixed"), (3, "adaptive"),
                                                          (5, "none"), (5, "fixed"), (5, "adaptive")]
    direct = simulate("adaptive", PaperSettings(), robots_baseline.polygon(5, 1.0)).metrics
    assert rows[-1]["IAE_P"] == direct["IAE_P"] and rows[-1]["IAE_S"] == direct["IAE_S"]


def test_the_figures_draw_r_robots(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from baselines.figures import write_episode

    square = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])
    assert sorted(geometry.hull_order(square).tolist()) == [0, 1, 2, 4]  # the inner point is not on it
    run = simulate("adaptive", PaperSettings(), geometry.regular_polygon(5, 0.6))
    paths = write_episode(run, "R = 5", tmp_path / "t.png", tmp_path / "e.png")
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_followers_change_place_as_the_triangle_changes_shape() -> None:
    """ClusterPlan.scheduled: steps at the switch times (right-continuous, rate 0) and, with
    a transition, the smoothstep whose rate is the finite difference of the places."""
    a, b = geometry.regular_polygon(5, 0.6), geometry.wedge(5, 0.7, np.pi / 12)
    step = ClusterPlan.scheduled(paper_plan(1), (14.0, 46.0), [a, b, a])
    for t, expected in ((13.9, a), (14.0, b), (45.9, b), (46.0, a)):
        q, rate = step(t)
        np.testing.assert_allclose(q[0, 3:], expected, rtol=0, atol=1e-15)  # a + (b - a): rounding
        np.testing.assert_array_equal(rate[0, 6:], 0.0)
    smooth = ClusterPlan.scheduled(paper_plan(1), (14.0, 46.0), [a, b, a], transition=6.0)
    h = 1e-5
    for t in (12.0, 13.5, 14.0, 16.0, 44.0):
        q, rate = smooth(t)
        fd = (smooth(t + h)[0] - smooth(t - h)[0]) / (2 * h)
        np.testing.assert_allclose(rate[0, 3:], fd[0, 3:], rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(smooth(30.0)[0][0, 3:], b, rtol=0, atol=1e-15)


def test_the_followers_blend_is_the_shape_schedules_own() -> None:
    """blend_batch and shape_point share switch_weight: three columns scheduled by each give
    the same bits."""
    from formation_env.planning.kernels import blend_batch
    from formation_env.planning.shapes import ShapeSchedule

    rng = np.random.default_rng(4)
    times = np.sort(rng.uniform(5, 50, (6, 3)), axis=1) + np.arange(3) * 8.0
    shapes = np.column_stack([rng.uniform(0.5, 2, (24, 2)), rng.uniform(0.3, 2.5, 24)]).reshape(6, 4, 3)
    for transition in (0.0, 4.0):
        sched = ShapeSchedule(times, shapes, transition)
        t = rng.uniform(0, 80, 6)
        s, rate = sched(t)
        out, out_rate = np.empty((6, 3)), np.empty((6, 3))
        blend_batch(sched.times, sched.shapes, sched.transition, t, out, out_rate)
        np.testing.assert_array_equal(out, s)
        np.testing.assert_array_equal(out_rate, rate)


def test_every_held_shape_is_checked_for_coinciding_robots() -> None:
    a = geometry.regular_polygon(4, 0.6)
    bad = a.copy()
    bad[3:5] = [0.0, 0.0]  # the follower on the centroid of an isosceles triangle: fine
    ClusterPlan.scheduled(paper_plan(1), (14.0,), [a, bad])
    front = np.r_[1.0, 1.0, np.pi / 3, 0.0, np.sqrt(3) / 3]  # the follower on R1
    with pytest.raises(ConfigError, match="robots 1 and 4 coincide .* at shape 1"):
        ClusterPlan.scheduled(paper_plan(1), (14.0,), [np.r_[1.0, 1.0, np.pi / 3, 0.0, -1.0], front])


def test_a_one_formation_cluster_plan_evaluates_along_a_time_grid() -> None:
    a, b = geometry.regular_polygon(4, 0.6), geometry.regular_polygon(4, 0.7)
    cp = ClusterPlan.scheduled(paper_plan(1), (14.0,), [a, b], transition=4.0)
    grid = np.array([0.0, 13.0, 14.5, 20.0])
    q, rate = cp(grid)
    assert q.shape == rate.shape == (4, 8)
    for k, t in enumerate(grid):
        qk, rk = cp(t)
        np.testing.assert_array_equal(q[k], qk[0])
        np.testing.assert_array_equal(rate[k], rk[0])


def test_a_tabulated_plan_keeps_its_table() -> None:
    from formation_env.planning import tabulate

    table = tabulate(line_plan(1), 10.0, 0.1)  # a one-formation FormationPlan over a TrajectoryTable
    with pytest.raises(ConfigError, match="analytic plan"):
        ClusterPlan.constant(table, geometry.regular_polygon(4, 0.6))
    cp = ClusterPlan(table, [[0.0, -1.0]])  # the table's triangle, a follower held behind it
    np.testing.assert_array_equal(cp(3.0)[0][:, :6], table(3.0)[0])
