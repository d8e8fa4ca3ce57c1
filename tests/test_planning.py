"""Off-line planning layer against independent truth: central finite differences, the
paper's Section V formulas written out, the formation inverse kinematics (R1 ahead of the
centroid), sampled speeds, and per-formation reproducibility of random plans."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation_env import geometry as g
from formation_env import planning as P
from formation_env.errors import ConfigError, DegenerateFormationError, InputError

H = 1e-4  # finite-difference step [s]
DETERMINISTIC = ("paper", "circle", "lemniscate", "line")


def central_difference(plan, t, h=H):
    """(q(t + h) - q(t - h)) / 2h with the heading difference wrapped."""
    qp, _ = plan(t + h)
    qm, _ = plan(t - h)
    diff = qp - qm
    diff[:, 2] = g.wrap_angle(diff[:, 2])
    return diff / (2 * h)


def away_from_steps(plan, t, margin=10 * H):
    """Mask of times at least ``margin`` from a step switch (transition = 0)."""
    near = np.abs(t[:, None] - plan.shape.times) < margin
    return ~np.any(near & (plan.shape.transition[:, None] == 0), axis=1)


def plans_for_fd():
    yield from ((name, P.make_plan(name, n=2, transition=tr))
                for name in DETERMINISTIC for tr in (0.0, 6.0))
    for fam in P.FAMILIES:
        for tr in (0.0, 8.0):
            yield f"random_{fam}", P.random_plan(100, n=16, families=(fam,), transition=tr)


@pytest.mark.parametrize("name,plan", list(plans_for_fd()))
def test_derivative_matches_central_difference(name, plan):
    n = plan.num_formations
    rng = np.random.default_rng(0)
    t = rng.uniform(0.0, 150.0, size=(40, n))
    # also times inside every transition (or just around every step)
    width = np.where(plan.shape.transition > 0, plan.shape.transition, 1.0)
    finite = np.where(np.isfinite(plan.shape.times), plan.shape.times, 0.0)
    inside = finite.T[None] + width[None, None] * rng.uniform(-0.6, 0.6, (10,) + finite.T.shape)
    t = np.concatenate([t, inside.reshape(-1, n)])
    for row in t:
        q, qdot = plan(row)
        fd = central_difference(plan, row)
        ok = away_from_steps(plan, row)
        np.testing.assert_allclose(qdot[ok], fd[ok], rtol=1e-6, atol=1e-7, err_msg=name)
        assert np.all(qdot[:, 3:][plan.shape.transition == 0] == 0)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**40), episode=st.integers(0, 1000),
       transition=st.sampled_from([0.0, 2.0, 8.0]), t=st.floats(0.0, 500.0))
def test_random_plan_derivative_hypothesis(seed, episode, transition, t):
    plan = P.random_plan(seed, episode, n=4, transition=transition)
    times = t + np.arange(4) * 3.7
    _, qdot = plan(times)
    ok = away_from_steps(plan, times)
    np.testing.assert_allclose(qdot[ok], central_difference(plan, times)[ok],
                               rtol=1e-6, atol=1e-7)


def test_paper_plan_reproduces_section_v():
    plan = P.paper_plan()
    t = np.array([0.0, 7.3, 13.999, 14.0, 14.001, 20.0, 30.0, 45.999, 46.0, 46.001, 59.0])
    w = np.pi / 30
    rows = [plan(ti) for ti in t]
    q = np.array([r[0][0] for r in rows])
    qdot = np.array([r[1][0] for r in rows])
    xd, yd, ydd = 0.2, -4 * w * np.sin(w * t), -4 * w * w * np.cos(w * t)
    np.testing.assert_allclose(q[:, 0], 0.2 * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(q[:, 1], 4 * np.cos(w * t), rtol=0, atol=1e-12)
    # the paper's psi_Fd = pi/2 - theta, theta = arctan(dy/dt / dx/dt) (dx/dt = 0.2 > 0)
    np.testing.assert_allclose(q[:, 2], np.pi / 2 - np.arctan(yd / xd), rtol=0, atol=1e-12)
    np.testing.assert_allclose(qdot[:, 0], 0.2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(qdot[:, 1], yd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(qdot[:, 2], -(ydd / xd) / (1 + (yd / xd) ** 2), atol=1e-12)
    before = np.array([1.0, 1.0, np.pi / 3])
    during = np.array([0.75, 1.5, np.pi / 6])
    expected = np.where(((t >= 14) & (t < 46))[:, None], during, before)
    np.testing.assert_array_equal(q[:, 3:], expected)
    np.testing.assert_array_equal(qdot[:, 3:], 0.0)
    assert P.PAPER_SWITCH_TIMES == (14.0, 46.0)


def test_paper_plan_smooth_transition_is_centred_and_monotone():
    T = 4.0
    plan = P.paper_plan(transition=T)
    step = P.paper_plan()
    for ts in (14.0, 46.0):
        q_mid = plan(ts)[0][0, 3:]
        lo, hi = step(ts - 1.0)[0][0, 3:], step(ts + 1.0)[0][0, 3:]
        np.testing.assert_allclose(q_mid, (lo + hi) / 2, atol=1e-12)
        for outside in (ts - T / 2 - 1e-9, ts + T / 2 + 1e-9, ts - 5, ts + 5):
            np.testing.assert_allclose(plan(outside)[0][0, 3:], step(outside)[0][0, 3:])
        t = np.linspace(ts - T / 2, ts + T / 2, 201)
        shapes = np.array([plan(x)[0][0, 3:] for x in t])
        sign = np.sign(hi - lo)
        assert np.all(np.diff(shapes, axis=0) * sign >= -1e-15)
        rates = np.array([plan(x)[1][0, 3:] for x in (ts - T / 2, ts + T / 2)])
        np.testing.assert_allclose(rates, 0.0, atol=1e-12)  # C1 at the ends


def all_family_plans():
    plans = [P.make_plan(name, n=1) for name in DETERMINISTIC]
    plans.append(P.random_plan(7, n=64))
    return P.FormationPlan.concatenate(plans)


def test_heading_points_along_path_velocity():
    plan = all_family_plans()
    for t in np.linspace(0.0, 200.0, 57):
        q, qdot = plan(t)
        v = qdot[:, :2]
        speed = np.linalg.norm(v, axis=1)
        direction = np.stack([np.sin(q[:, 2]), np.cos(q[:, 2])], axis=1)
        np.testing.assert_allclose(np.sum(direction * v, axis=1), speed, rtol=1e-12)
        # geometry's inverse kinematics puts R1 ahead of the centroid along the velocity
        ahead = g.inverse(q)[:, 0:2] - q[:, 0:2]
        cross = ahead[:, 0] * v[:, 1] - ahead[:, 1] * v[:, 0]
        assert np.all(np.sum(ahead * v, axis=1) > 0)
        np.testing.assert_allclose(cross / (np.linalg.norm(ahead, axis=1) * speed), 0.0,
                                   atol=1e-12)
        assert np.all((q[:, 2] >= -np.pi) & (q[:, 2] < np.pi))


def test_random_plan_does_not_depend_on_batch():
    s = 12345
    batch = P.random_plan(s, episode=3, n=64, transition=5.0)
    rng = np.random.default_rng(1)
    t = rng.uniform(0, 120, 64)
    q_batch, qd_batch = batch(t)
    for k in range(64):
        single = P.random_plan(np.array([s + k]), episode=3, transition=5.0)
        q, qd = single(t[k])
        np.testing.assert_array_equal(q[0], q_batch[k])
        np.testing.assert_array_equal(qd[0], qd_batch[k])
        assert single.family[0] == batch.family[k]
    # reordered / sub-batch seeds give the same rows
    idx = np.array([5, 60, 0, 33])
    sub = P.random_plan(s + idx, episode=np.full(4, 3), transition=5.0)
    np.testing.assert_array_equal(sub(t[idx])[0], q_batch[idx])
    np.testing.assert_array_equal(batch.select(idx)(t[idx])[0], q_batch[idx])


def test_random_plans_differ_across_seeds_and_episodes():
    t = np.full(32, 10.0)
    a = P.random_plan(0, n=32)(t)[0]
    b = P.random_plan(32, n=32)(t)[0]
    c = P.random_plan(0, episode=1, n=32)(t)[0]
    assert np.all(np.any(a != b, axis=1))
    assert np.all(np.any(a != c, axis=1))
    rows = np.round(a, 9)
    assert np.unique(rows, axis=0).shape[0] == 32  # 32 seeds, 32 different plans
    families = P.random_plan(0, n=400).family
    assert set(families) == set(P.FAMILIES)


def robot_velocities(plan, t):
    q, qdot = plan(t)
    return np.einsum("nij,nj->ni", g.inverse_jacobian(q), qdot).reshape(-1, 3, 2)


def test_random_plan_bounds():
    v_lo, v_hi, r_min = 0.1, 0.4, 1.5  # the documented defaults
    plan = P.random_plan(2024, n=256)
    sched = plan.shape
    assert np.all((sched.shapes[..., :2] >= 0.6) & (sched.shapes[..., :2] <= 1.6))
    assert np.all((sched.shapes[..., 2] >= np.pi / 8) & (sched.shapes[..., 2] <= np.pi / 2))
    assert np.all(np.diff(sched.times, axis=1) >= 8.0) and np.all(sched.times[:, 0] >= 8.0)
    for t in np.linspace(0.0, 300.0, 151):
        q, qdot = plan(t)
        _, vel, acc = plan.path.evaluate(t)
        speed = np.linalg.norm(vel, axis=1)
        assert np.all(speed <= v_hi + 1e-12) and np.all(speed >= 0.46 * v_lo)
        curvature = np.abs(vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]) / speed**3
        assert np.all(curvature <= 1 / r_min * (1 + 1e-9))
        assert np.all(np.abs(qdot[:, 2]) <= v_hi / r_min + 1e-12)
        assert not np.any(g.infeasible_shape_mask(q))
        robot_speed = np.linalg.norm(robot_velocities(plan, t), axis=-1)
        assert np.all(robot_speed < 0.75)


@pytest.mark.parametrize("kwargs", [{}, {"transition": 5.0}, {"transition": 8.0},
                                    {"num_switches": 0}, {"side_range": (0.2, 3.0), "families": ("smooth",)}])
def test_a_certified_random_schedule_passes_the_checks_it_skips(kwargs):
    """RandomPlanSpec skips ShapeSchedule's checks only where the ranges guarantee them: the
    same draw, checked, is the same schedule (transition = switch_gap low is not certified:
    the running sum of the gaps may round below it, so those plans keep the checks)."""
    import dataclasses

    spec = P.families.RandomPlanSpec.build(**kwargs)
    assert spec.shape_certified == (kwargs.get("transition", 0.0) < 8.0)
    seeds, episodes = np.arange(500, dtype=np.uint64), np.full(500, 3, dtype=np.uint64)
    plan = spec.draw(seeds, episodes)
    # the same draw through every check (ShapeSchedule's, SinusoidPath's, FormationPlan's)
    checked = dataclasses.replace(spec, shape_certified=False, path_certified=False).draw(seeds, episodes)
    for name in ("times", "shapes", "transition"):
        np.testing.assert_array_equal(getattr(checked.shape, name), getattr(plan.shape, name))
    for name in ("offset", "velocity", "amplitude", "frequency", "phase"):
        np.testing.assert_array_equal(getattr(checked.path, name), getattr(plan.path, name))
    np.testing.assert_array_equal(checked.family, plan.family)


def test_a_scenarios_random_plan_follows_its_keywords_when_they_are_edited():
    """The checked keywords are cached per scenario, and re-checked when plan_kwargs changes."""
    from formation_env.envs.scenarios import SCENARIOS

    sc = SCENARIOS["train"].replace(name="edited", plan_kwargs={"families": ("circle",)})
    keys, episodes = np.arange(6, dtype=np.uint64), np.zeros(6, dtype=np.uint64)
    assert set(sc.make_plan(keys, episodes).family) == {"circle"}
    sc.plan_kwargs["families"] = ("line",)
    assert set(sc.make_plan(keys, episodes).family) == {"line"}
    sc.plan_kwargs["speed_range"] = (0.5, 0.1)
    with pytest.raises(ConfigError, match="speed_range"):
        sc.make_plan(keys, episodes)


def test_an_uncertified_random_schedule_is_still_checked():
    """Sides below the geometry's MIN_DISTANCE: not certified, and the check catches them."""
    spec = P.families.RandomPlanSpec.build(side_range=(1e-8, 2e-8))
    assert not spec.shape_certified
    with pytest.raises(DegenerateFormationError, match="not a triangle"):
        spec.draw(np.arange(4, dtype=np.uint64), np.zeros(4, dtype=np.uint64))


def test_random_plan_shapes_feasible_during_transitions():
    plan = P.random_plan(5, n=64, transition=8.0, side_range=(0.3, 2.0),
                         angle_range=(0.05, np.pi - 0.05))
    mid = np.where(np.isfinite(plan.shape.times), plan.shape.times, 0.0)
    for j in range(mid.shape[1]):
        for frac in (-0.5, -0.2, 0.0, 0.3, 0.5):
            q, _ = plan(mid[:, j] + frac * 8.0)
            assert not np.any(g.infeasible_shape_mask(q))
            assert np.all((q[:, 3:5] >= 0.3) & (q[:, 3:5] <= 2.0))


@pytest.mark.parametrize("name", DETERMINISTIC)
def test_default_plans_are_drivable(name):
    """Paper's shapes, steps: robot speeds < 0.75 m/s, velocity-direction rates < 1 rad/s."""
    t = np.linspace(0.0, 150.0, 1501)
    t = t[np.all(np.abs(t[:, None] - np.array(P.PAPER_SWITCH_TIMES)) > 10 * H, axis=1)]
    plan = P.make_plan(name, n=t.size)  # one formation per time: a single batched call
    v = robot_velocities(plan, t)
    a = (robot_velocities(plan, t + H) - robot_velocities(plan, t - H)) / (2 * H)
    speed = np.linalg.norm(v, axis=-1)
    turn = (v[..., 0] * a[..., 1] - v[..., 1] * a[..., 0]) / speed**2
    centroid = np.linalg.norm(plan(t)[1][:, :2], axis=1)
    assert 0.1 <= centroid.min() and centroid.max() <= 0.5
    assert np.max(speed) < 0.75 and np.min(speed) > 0.05
    assert np.max(np.abs(turn)) < 1.0


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0), min_size=14, max_size=14), st.booleans())
def test_speed_lower_bound_is_a_lower_bound(params, paired):
    vx, vy, ax1, ay1, ax2, ay2, wx1, wy1, wx2, wy2, px1, py1, px2, py2 = params
    if paired:
        wy1, wy2 = wx1, wx2
    amp = np.array([[[ax1, ax2], [ay1, ay2]]])
    freq = np.array([[[wx1, wx2], [wy1, wy2]]])
    phase = np.array([[[px1, px2], [py1, py2]]])
    path = P.SinusoidPath._trusted(offset=np.zeros((1, 2)), velocity=np.array([[vx, vy]]),
                                   amplitude=amp, frequency=freq, phase=phase)
    bound = path.speed_lower_bound()[0]
    t = np.linspace(0.0, 300.0, 15001)[:, None, None]
    vel = np.array([vx, vy]) + np.sum(amp * freq * np.cos(freq * t + phase), axis=-1)
    assert np.min(np.linalg.norm(vel, axis=-1)) >= bound - 1e-9


def test_circle_bound_is_exact_and_paths_start_where_documented():
    path = P.circle_plan(radius=3.0, speed=0.25).path
    assert path.speed_lower_bound()[0] == pytest.approx(0.25, rel=1e-12)
    q, qdot = P.circle_plan(center=(1.0, 2.0), radius=3.0, speed=0.3, clockwise=True)(0.0)
    np.testing.assert_allclose(q[0, :2], [1.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(qdot[0, :2], [-0.3, 0.0], atol=1e-12)
    assert qdot[0, 2] > 0  # clockwise: heading measured clockwise grows
    q, qdot = P.line_plan(speed=0.2, heading=0.0, start=(1.0, 1.0))(5.0)
    np.testing.assert_allclose(q[0, :3], [1.0, 2.0, 0.0], atol=1e-12)
    q, qdot = P.lemniscate_plan(width=4.0, height=2.0, speed=0.35)(0.0)
    assert np.linalg.norm(qdot[0, :2]) == pytest.approx(0.35)
    start = P.random_plan(9, n=50, start_box=1.5)(0.0)[0]
    assert np.all(np.abs(start[:, :2]) <= 1.5)


def test_concatenate_select_replace_and_scalar_time():
    parts = [P.paper_plan(2), P.circle_plan(), P.line_plan(),
             P.random_plan(3, n=3, num_switches=1)]
    plan = P.FormationPlan.concatenate(parts)
    assert plan.num_formations == len(plan) == 7
    t = np.linspace(3.0, 70.0, 7)
    q, qd = plan(t)
    start = 0
    for part in parts:
        n = part.num_formations
        q_part, qd_part = part(t[start:start + n])
        np.testing.assert_array_equal(q[start:start + n], q_part)
        np.testing.assert_array_equal(qd[start:start + n], qd_part)
        start += n
    np.testing.assert_array_equal(plan(20.0)[0], plan(np.full(7, 20.0))[0])
    new = P.random_plan(99, n=2)
    replaced = plan.replace(np.array([6, 1]), new)
    q_r = replaced(t)[0]
    np.testing.assert_array_equal(q_r[[0, 2, 3, 4, 5]], q[[0, 2, 3, 4, 5]])
    np.testing.assert_array_equal(q_r[[6, 1]], new(t[[6, 1]])[0])
    assert list(plan.select(np.array([2, 0])).family) == ["circle", "paper"]


def test_plan_table_writes_rows_as_replace_would():
    """The env's in-place re-planning against FormationPlan.replace (the immutable route),
    including rows that need more path terms or switches than the table holds, and family
    names longer than the ones already there."""
    table = P.PlanTable(P.FormationPlan.concatenate([P.paper_plan(2), P.line_plan()]))
    reference = table.plan
    t = np.linspace(0.0, 60.0, 3)
    for idx, new in ((np.array([1]), P.circle_plan()),
                     (np.array([2, 0]), P.random_plan(7, n=2, num_switches=5)),
                     (np.array([0]), P.lemniscate_plan())):
        table.write(idx, new)
        reference = reference.replace(idx, new)
        for got, want in zip(table.plan(t), reference(t), strict=True):
            np.testing.assert_array_equal(got, want)
        assert list(table.plan.family) == list(reference.family)
    with pytest.raises(ConfigError, match="one index per formation"):
        table.write(np.array([0, 1]), P.circle_plan())


def test_make_plan_dispatch():
    assert set(DETERMINISTIC) <= set(P.PLAN_NAMES) and "random" in P.PLAN_NAMES
    q = P.make_plan("circle", n=3, radius=5.0)(0.0)[0]
    np.testing.assert_allclose(q[:, 1], -5.0)
    assert P.make_plan("paper", seeds=np.arange(4)).num_formations == 4
    a = P.make_plan("random", seeds=np.arange(10, 14), episode=2)(1.0)[0]
    np.testing.assert_array_equal(a, P.random_plan(np.arange(10, 14), 2)(1.0)[0])
    np.testing.assert_array_equal(P.make_plan("random", n=4, seeds=10, episode=2)(1.0)[0], a)
    assert set(P.make_plan("random_smooth", n=8, seeds=0).family) == {"smooth"}
    assert P.make_plan("random", n=5).num_formations == 5  # entropy seed


def test_bad_input_raises():
    with pytest.raises(ConfigError, match="unknown plan .*; known: paper, circle"):
        P.make_plan("spiral")
    with pytest.raises(ConfigError, match="does not take"):
        P.make_plan("circle", radious=3.0)
    plan = P.paper_plan(3)
    with pytest.raises(InputError, match="NaN"):
        plan(np.array([0.0, np.nan, 1.0]))
    with pytest.raises(InputError, match="inf"):
        plan(np.inf)
    with pytest.raises(InputError, match="shape"):
        plan(np.zeros(2))
    with pytest.raises(InputError, match="shape"):
        plan(np.zeros((3, 1)))
    with pytest.raises(InputError, match="numeric"):
        plan("soon")
    for bad in ([0.0, 1.0, 1.0], [1.0, -1.0, 1.0], [1.0, 1.0, 0.0], [1.0, 1.0, np.pi],
                [1.0, 1.0, 4.0]):
        with pytest.raises(DegenerateFormationError, match="not a triangle"):
            P.ShapeSchedule.tile([10.0], [[1.0, 1.0, 1.0], bad])
    with pytest.raises(ConfigError, match="NaN"):
        P.ShapeSchedule.tile([], [[1.0, np.nan, 1.0]])
    with pytest.raises(ConfigError, match="increase"):
        P.ShapeSchedule.tile([20.0, 10.0], [[1, 1, 1]] * 3)
    with pytest.raises(ConfigError, match="increase"):
        P.ShapeSchedule.tile([10.0, 12.0], [[1, 1, 1]] * 3, transition=3.0)
    with pytest.raises(ConfigError, match="increase"):
        P.ShapeSchedule.tile([np.inf, 12.0], [[1, 1, 1]] * 3)
    with pytest.raises(ConfigError, match=">= 0"):
        P.paper_plan(transition=-1.0)
    with pytest.raises(ConfigError, match="n"):
        P.paper_plan(0)
    with pytest.raises(ConfigError, match="radius"):
        P.circle_plan(radius=0.0)
    with pytest.raises(ConfigError, match="seeds"):
        P.random_plan(-1)
    with pytest.raises(ConfigError, match="seeds"):
        P.random_plan(np.array([0.5]))
    with pytest.raises(ConfigError, match="families"):
        P.random_plan(0, families=("spiral",))
    with pytest.raises(ConfigError, match="transition"):
        P.random_plan(0, transition=20.0)
    with pytest.raises(ConfigError, match="formations"):
        P.FormationPlan(P.paper_plan(2).path, P.paper_schedule(3))


def sinusoid(velocity, amp, freq, phase):
    return P.SinusoidPath(np.zeros((1, 2)), np.array([velocity], float),
                          np.array([amp], float), np.array([freq], float),
                          np.array([phase], float))


def test_vanishing_path_speed_is_rejected():
    with pytest.raises(ConfigError, match="stop"):  # back and forth on a segment
        sinusoid([0, 0], [[2.0], [1.0]], [[0.1], [0.1]], [[0.0], [0.0]])
    with pytest.raises(ConfigError, match="stop"):  # stationary
        sinusoid([0, 0], [[0.0], [0.0]], [[0.0], [0.0]], [[0.0], [0.0]])
    with pytest.raises(ConfigError, match="stop"):  # drift cancelled once per period
        sinusoid([0.2, 0], [[2.0], [0.0]], [[0.1], [0.1]], [[0.0], [0.0]])
    # a zero the construction-time screen cannot see still fails loudly at evaluation
    path = P.SinusoidPath._trusted(offset=np.zeros((1, 2)), velocity=np.zeros((1, 2)),
                                   amplitude=np.zeros((1, 2, 0)), frequency=np.zeros((1, 2, 0)),
                                   phase=np.zeros((1, 2, 0)))
    with pytest.raises(ConfigError, match="formation 0 stops"):
        P.FormationPlan(path, P.paper_schedule())(1.0)
    # positive but varying speed is accepted (lemniscate, paper)
    sinusoid([0, 0], [[2.0, 0.0], [0.0, 1.0]], [[0.1, 0.2], [0.1, 0.2]], [[0, 0], [0, 0]])


def test_large_batch_evaluates():
    plan = P.random_plan(0, n=65536)
    q, qdot = plan(np.linspace(0.0, 60.0, 65536))
    assert q.shape == qdot.shape == (65536, 6) and q.dtype == np.float64
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(qdot))


def _table(name, rows, dt=0.1, speed=0.3):
    """A straight-line trajectory table of ``rows`` rows (shape changing) for PlanTable tests."""
    t = np.arange(rows) * dt
    values = np.zeros((rows, 12))
    values[:, 0], values[:, 2], values[:, 6] = speed * t, np.pi / 2, speed
    values[:, 3], values[:, 4], values[:, 5] = 1.0 + 0.01 * t, 1.0, 1.0
    values[:, 9] = 0.01
    return P.TrajectoryTable(values, dt, name)


def test_plan_table_writes_tabulated_rows_as_replace_would():
    """Mixes of tabulated and analytic formations: the table arrays follow replace(), a
    table is stored once however many formations share it, freed slots are reused, a
    longer table grows the rows, and with no table left the arrays are zero-size again."""
    table = P.PlanTable(P.FormationPlan.concatenate([P.paper_plan(2), P.line_plan()]))
    assert table.table_slots == 0
    reference = table.plan
    a, b, c = _table("a", 50), _table("b", 80, speed=0.2), _table("c", 30)
    t = np.array([0.0, 1.3, 4.9 + 0.05, 7.0, 100.0])
    steps = ((np.array([1]), P.FormationPlan.from_table(a)),
             (np.array([0, 2]), P.FormationPlan.from_table(a, 2)),  # the same table: one slot
             (np.array([1]), P.circle_plan()),
             (np.array([2]), P.FormationPlan.from_table(b)),  # more rows: grows
             (np.array([0]), P.FormationPlan.concatenate([P.FormationPlan.from_table(c)])),
             (np.array([0, 2]), P.random_plan(3, n=2, num_switches=6)))  # analytic again
    for idx, new in steps:
        table.write(idx, new)
        reference = reference.replace(idx, new)
        for time in (t[:3], t[2:]):
            for got, want in zip(table.plan(time), reference(time), strict=True):
                np.testing.assert_array_equal(got, want)
        assert list(table.plan.tabulated) == list(reference.tabulated)
        if idx.size == 2 and new.tables is not None:
            assert table.table_slots == 1
    assert table.table_slots == 0 and table.plan.tables is None


def test_plan_table_reuses_freed_slots():
    table = P.PlanTable(P.FormationPlan.from_table(_table("first", 40), 4))
    for k in range(40):  # a fresh table per reset, as a random trajectory factory makes
        table.write(np.array([k % 4]), P.FormationPlan.from_table(_table(f"t{k}", 40 + k % 3)))
        want = table.plan.tables[k % 4]
        assert want.name == f"t{k}"
        np.testing.assert_array_equal(table.plan(np.full(4, 2.0))[0][k % 4], want(2.0)[0][0])
    assert table.table_slots <= 8


def test_one_formation_plan_evaluates_a_time_grid():
    t = np.linspace(0.0, 60.0, 37)
    for plan in (P.paper_plan(), P.FormationPlan.from_table(_table("grid", 700))):
        q, qd = plan(t)
        want = plan.select(np.zeros(t.size, dtype=np.intp))(t)
        np.testing.assert_array_equal(q, want[0])
        np.testing.assert_array_equal(qd, want[1])
    np.testing.assert_array_equal(P.paper_plan()(t)[0], P.paper_plan(t.size)(t)[0])
    with pytest.raises(InputError, match="shape"):
        P.paper_plan(2)(t)  # several formations still need one time each
