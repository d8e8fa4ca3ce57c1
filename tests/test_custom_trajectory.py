"""User-defined tasks through the whole loop: a function of t tabulated on the control grid
is what the compiled env step runs (bit for bit, every face, partial resets, mixes with
analytic plans), the paper's plan passed as a function gives the paper scenario's episode,
the waypoint spline against finite differences, and the validation errors."""

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import formation_env
from baselines.policy import BaselinePolicy
from formation_env import geometry as g
from formation_env import planning as P
from formation_env.envs.sb3 import make_vec_env
from formation_env.envs.scenarios import SCENARIOS, Scenario
from formation_env.errors import ConfigError
from formation_env.sim.simulator import Randomization

ROOT = Path(__file__).resolve().parents[1]
DT = 0.1
DURATION = 40.0
K = 400
LAYERS = ("velocity", "compensation", "residual")

warnings.filterwarnings("ignore", message="ignoring unknown reset option")


def s_curve(t):
    """An analytic S-curve (x = 0.3 t, y = 1.5 sin(0.15 t) [m]) whose shape breathes; every
    rate exact. psiF = atan2(x', y') (clockwise from +y), not wrapped on purpose: the
    table keeps what fn gives."""
    t = np.asarray(t, dtype=np.float64)
    vx, ax = 0.3 + 0.0 * t, 0.0 * t
    vy, ay = 0.225 * np.cos(0.15 * t), -0.03375 * np.sin(0.15 * t)
    q = np.stack([0.3 * t, 1.5 * np.sin(0.15 * t), np.arctan2(vx, vy),
                  1.0 + 0.25 * np.sin(0.2 * t), 1.2 - 0.2 * np.cos(0.1 * t),
                  np.pi / 3 + 0.3 * np.sin(0.05 * t)], axis=-1)
    qd = np.stack([vx, vy, (vy * ax - vx * ay) / (vx**2 + vy**2),
                   0.05 * np.cos(0.2 * t), 0.02 * np.sin(0.1 * t), 0.015 * np.cos(0.05 * t)], axis=-1)
    return q, qd


GRID = np.arange(K + 1) * DT
EXPECTED = s_curve(GRID)


def scenario(**kwargs):
    return Scenario.from_trajectory("s_curve", s_curve, DURATION, **kwargs)


def assert_on_grid(core, n, expected=EXPECTED):
    """Formation n's q_des, q_des_dot are fn's row at its step count, bit for bit."""
    k = int(core.sim.step_count[n])
    s = core.signals
    q, qd = (expected[0][k], expected[1][k]) if k <= K else (expected[0][K], np.zeros(6))
    np.testing.assert_array_equal(s["q_des"][n], q, err_msg=f"formation {n}, step {k}")
    np.testing.assert_array_equal(s["q_des_dot"][n], qd, err_msg=f"formation {n}, step {k}")
    # the numpy API (what BaselinePolicy reads) agrees at the same time
    q_np, qd_np = core._plan(core.sim.t)
    np.testing.assert_array_equal(q_np[n], q)
    np.testing.assert_array_equal(qd_np[n], qd)


class Driver:
    """Actions that keep a formation on its task at any action layer: the paper's
    controller (no compensation) plus noise, or a noisy residual on the env's baseline."""

    def __init__(self, core, seed=0):
        self.core, self.rng = core, np.random.default_rng(seed)
        self.policy = None if core.action_layer == "residual" else BaselinePolicy(core, "none")

    def __call__(self):
        noise = 0.2 * self.rng.uniform(-1, 1, (self.core.n, 3, 2))
        return noise if self.policy is None else self.policy.actions() + 0.1 * noise

    def parallel(self):
        a = self()[0]
        return {f"robot_{i}": a[i] for i in range(3)}


@pytest.mark.parametrize("layer", LAYERS)
def test_parallel_env_q_des_is_fn_on_the_grid_at_every_step(layer):
    env = formation_env.parallel_env(scenario=scenario(), action_layer=layer)
    assert env.max_cycles == K  # the episode follows the duration
    env.reset(seed=3)
    drive = Driver(env.core)
    drive.policy and drive.policy.reset()
    steps = 0
    while True:
        assert_on_grid(env.core, 0)
        if not env.agents:
            break
        _, _, term, trunc, _ = env.step(drive.parallel())
        steps += 1
    assert steps == K and trunc["robot_0"] and not term["robot_0"]
    # the robots started at rest on the desired formation at t = 0, heading along the path
    env.reset(seed=3)
    pose = env.core.signals["pose"][0]
    np.testing.assert_allclose(pose[:, :2].reshape(6), g.inverse(EXPECTED[0][0]), atol=1e-12)
    np.testing.assert_allclose(pose[:, 2], np.pi / 2 - EXPECTED[0][0, 2], atol=1e-12)


def test_after_the_table_the_last_row_holds_with_zero_rate():
    env = formation_env.parallel_env(scenario=scenario(), action_layer="residual", max_cycles=K + 15)
    env.reset(seed=0)
    for _ in range(K + 15):
        env.step({a: np.zeros(2) for a in env.agents})
        assert_on_grid(env.core, 0)
    assert env.core.sim.step_count[0] == K + 15
    np.testing.assert_array_equal(env.core.signals["q_des_dot"][0], 0.0)


def test_vec_env_partial_resets_and_a_mix_with_analytic_plans():
    """Auto-resets at staggered times (explicit partial resets shift the formations' clocks),
    then a switch to the analytic paper scenario mid-run: every formation reads its own
    plan at its own step, whether tabulated or not."""
    venv = make_vec_env(5, scenario=scenario(), action_layer="compensation", max_cycles=30)
    venv.seed(7)
    venv.reset()
    core = venv.core
    paper = P.paper_plan()
    rng = np.random.default_rng(1)
    mixed = 0
    for step in range(160):
        if step in (4, 11, 17):
            core.restart(indices=np.array([step % 5, (step + 2) % 5]))
        if step == 70:
            venv.set_attr("scenario", "paper")  # effective at each formation's next reset
        if step == 120:
            venv.set_attr("scenario", scenario())  # a new TrajectoryTask: a second table
        tab = core._plans.plan.tabulated
        mixed += bool(tab.any() and not tab.all())
        for n in range(5):
            if tab[n]:
                assert_on_grid(core, n)
            else:
                q, qd = paper(np.full(1, core.sim.t[n]))
                np.testing.assert_array_equal(core.signals["q_des"][n], q[0])
                np.testing.assert_array_equal(core.signals["q_des_dot"][n], qd[0])
        venv.step(0.2 * rng.uniform(-1, 1, (15, 2)).astype(np.float32))
    assert mixed > 10  # the batch really held both kinds for a while
    assert core._plans.table_slots <= 2  # freed table slots are reused


def test_reset_option_switches_to_a_user_scenario():
    env = formation_env.parallel_env(scenario="paper")
    env.reset(seed=0)
    env.reset(seed=0, options={"scenario": scenario()})
    assert env.max_cycles == K
    for _ in range(5):
        env.step({a: np.zeros(2) for a in env.agents})
        assert_on_grid(env.core, 0)


def run_episode(env_or_venv, seed, actions):
    """Observations and rewards of one episode (a parallel_env driven by :class:`Driver`
    seeded ``actions``, or a VecEnv's steps under the array ``actions``)."""
    if hasattr(env_or_venv, "possible_agents"):
        obs, _ = env_or_venv.reset(seed=seed)
        drive = Driver(env_or_venv.core, actions)
        drive.policy and drive.policy.reset()
        out_obs, out_rew = [np.stack(list(obs.values()))], []
        while env_or_venv.agents:
            obs, rew, _, _, infos = env_or_venv.step(drive.parallel())
            out_obs.append(np.stack(list(obs.values())))
            out_rew.append(list(rew.values()))
        return np.array(out_obs), np.array(out_rew), infos["robot_0"]["episode_metrics"]
    env_or_venv.seed(seed)
    out_obs, out_rew = [env_or_venv.reset()], []
    for a in actions:
        obs, rew, _, _ = env_or_venv.step(a)
        out_obs.append(obs)
        out_rew.append(rew)
    return np.array(out_obs), np.array(out_rew), None


@pytest.mark.parametrize("layer", LAYERS)
@pytest.mark.parametrize("builtin", ["paper", "test_noise", "test_payload"])
def test_the_paper_plan_as_a_function_gives_the_paper_scenarios(layer, builtin):
    """make_plan("paper") is itself a trajectory function; tabulated, it must give the
    built-in scenario's episode (robot randomisation included) to 1e-12."""
    reference = SCENARIOS[builtin]
    mine = Scenario.from_trajectory("paper_as_fn", P.make_plan("paper"), 60.0,
                                    randomization=reference.randomization)
    got = run_episode(formation_env.parallel_env(scenario=mine, action_layer=layer), 5, 2)
    want = run_episode(formation_env.parallel_env(scenario=builtin, action_layer=layer), 5, 2)
    assert got[0].shape == want[0].shape and len(got[1]) == 600
    np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-12)
    for key, value in want[2].items():
        assert got[2][key] == pytest.approx(value, rel=1e-12, abs=1e-12), key


def test_the_paper_plan_as_a_function_in_a_vec_env():
    mine = Scenario.from_trajectory("paper_as_fn", P.make_plan("paper"), 60.0,
                                    randomization=SCENARIOS["test_theta"].randomization)
    actions = 0.2 * np.random.default_rng(3).uniform(-1, 1, (100, 9, 2)).astype(np.float32)
    got = run_episode(make_vec_env(3, scenario=mine, action_layer="residual"), 11, actions)
    want = run_episode(make_vec_env(3, scenario="test_theta", action_layer="residual"), 11, actions)
    np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-12)


def test_numpy_api_interpolates_between_grid_times_and_holds_outside():
    plan = P.tabulate(s_curve, DURATION, DT, "s_curve")
    table = plan.tables[0]
    assert table.num_steps == K and table.duration == pytest.approx(DURATION)
    q, qd = plan(GRID)  # one formation over a grid of times: (K + 1, 6)
    np.testing.assert_array_equal(q, EXPECTED[0])
    np.testing.assert_array_equal(qd, EXPECTED[1])
    for k in (0, 7, 123, K - 1):
        for f in (0.25, 0.5):
            qi, qdi = plan((k + f) * DT)
            lo, hi = EXPECTED[0][k], EXPECTED[0][k + 1]
            np.testing.assert_allclose(qi[0], lo + f * (hi - lo), rtol=0, atol=1e-12)
            np.testing.assert_allclose(qdi[0], EXPECTED[1][k] + f * (EXPECTED[1][k + 1] - EXPECTED[1][k]),
                                       rtol=0, atol=1e-12)
    for t, k in ((-1.0, 0), (DURATION + 3.0, K)):
        qo, qdo = plan(t)
        np.testing.assert_array_equal(qo[0], EXPECTED[0][k])
        np.testing.assert_array_equal(qdo[0], 0.0)
    # a heading table crossing +-pi interpolates the short way
    values = np.zeros((3, 12))
    values[:, 2] = [3.1, -3.1, -3.0]
    values[:, 3:6] = [1.0, 1.0, 1.0]
    crossing = P.FormationPlan.from_table(P.TrajectoryTable(values, DT))
    mid = crossing(0.5 * DT)[0][0, 2]
    assert abs(g.wrap_angle(mid - np.pi)) < 1e-12


def test_mixed_plans_evaluate_each_formation_by_its_own_kind():
    tab = P.tabulate(s_curve, DURATION, DT)
    plan = P.FormationPlan.concatenate([P.paper_plan(), tab, P.circle_plan(), tab])
    assert list(plan.tabulated) == [False, True, False, True]
    t = np.array([3.0, 4.0, 5.0, 40.0])
    q, qd = plan(t)
    for n, part, tn in ((0, P.paper_plan(), 3.0), (1, tab, 4.0), (2, P.circle_plan(), 5.0), (3, tab, 40.0)):
        want = part(tn)
        np.testing.assert_array_equal(q[n], want[0][0])
        np.testing.assert_array_equal(qd[n], want[1][0])
    assert plan._table_arrays[0].shape[0] == 1  # one shared table, stored once
    assert P.paper_plan().tables is None and P.paper_plan()._table_arrays[0].shape[0] == 0


# ------------------------------------------------------------------ the waypoint spline
TIMES = np.array([0.0, 4.0, 9.0, 15.0, 20.0, 28.0])
POINTS = np.array([[0.0, 0.0], [1.2, 0.5], [2.0, 1.8], [3.5, 2.0], [4.5, 0.8], [6.0, 0.0]])
SHAPE_TIMES = np.array([0.0, 6.0, 10.0, 18.0])
SHAPES = np.array([[1.0, 1.0, np.pi / 3], [1.0, 1.0, np.pi / 3], [0.7, 1.4, np.pi / 5],
                   [1.1, 0.9, np.pi / 2]])


def spline(**kwargs):
    return P.waypoint_trajectory(TIMES, POINTS, shape_times=SHAPE_TIMES, shapes=SHAPES, **kwargs)


def central_difference(fn, t, h=1e-5):
    diff = fn(t + h)[0] - fn(t - h)[0]
    diff[..., 2] = g.wrap_angle(diff[..., 2])
    return diff / (2 * h)


def test_waypoint_spline_passes_through_its_waypoints_and_keyframes():
    fn = spline()
    q, qd = fn(TIMES)
    np.testing.assert_allclose(q[:, :2], POINTS, rtol=0, atol=1e-12)
    np.testing.assert_allclose(q[:, 2], np.arctan2(qd[:, 0], qd[:, 1]), rtol=0, atol=1e-12)  # along the path
    # Catmull-Rom velocities: the chord through the neighbours inside, one-sided at the ends
    np.testing.assert_allclose(qd[1:-1, :2], (POINTS[2:] - POINTS[:-2]) / (TIMES[2:] - TIMES[:-2])[:, None],
                               atol=1e-12)
    np.testing.assert_allclose(qd[0, :2], (POINTS[1] - POINTS[0]) / TIMES[1], atol=1e-12)
    qs, qds = fn(SHAPE_TIMES)
    np.testing.assert_allclose(qs[:, 3:], SHAPES, rtol=0, atol=1e-15)
    np.testing.assert_allclose(qds[:, 3:], 0.0, atol=1e-15)
    scalar = fn(9.0)
    assert scalar[0].shape == (6,) and np.array_equal(scalar[0], q[2])
    # explicit velocities are honoured
    v = np.tile([0.3, 0.1], (TIMES.size, 1))
    np.testing.assert_allclose(spline(velocities=v)(TIMES)[1][:, :2], v, atol=1e-12)


def test_waypoint_spline_rates_match_finite_differences_and_it_is_c1():
    fn = spline()
    t = np.random.default_rng(0).uniform(-3.0, 31.0, 400)
    knots = np.concatenate([TIMES, SHAPE_TIMES])
    t = t[np.min(np.abs(t[:, None] - knots), axis=1) > 1e-3]  # the heading rate jumps at a knot
    np.testing.assert_allclose(fn(t)[1], central_difference(fn, t), rtol=1e-6, atol=1e-7)
    # at the knots: position and velocity continuous (C1), one-sided differences agree
    h = 1e-6
    q, qd = fn(knots)
    for side in (-1.0, 1.0):
        one_sided = side * (fn(knots + side * h)[0][:, :2] - q[:, :2]) / h
        np.testing.assert_allclose(one_sided, qd[:, :2], atol=1e-5)
    np.testing.assert_allclose(fn(knots - 1e-9)[1][:, :2], fn(knots + 1e-9)[1][:, :2], atol=1e-7)
    # outside the waypoints: a straight line at the end velocity
    end = fn(TIMES[-1])
    after = fn(TIMES[-1] + 5.0)
    np.testing.assert_allclose(after[0][:2], end[0][:2] + 5.0 * end[1][:2], atol=1e-12)
    np.testing.assert_allclose(after[1][2], 0.0, atol=1e-15)


def test_closed_waypoint_loop_is_periodic_and_c1_across_the_seam():
    w = 2 * np.pi / 40.0
    t = np.linspace(0.0, 40.0, 11)
    pts = np.stack([3 * np.sin(w * t), 1.5 * np.sin(2 * w * t)], axis=1)  # figure-eight
    fn = P.waypoint_trajectory(t, pts, closed=True)
    assert fn.duration == 40.0
    times = np.linspace(0.0, 40.0, 57)
    np.testing.assert_allclose(fn(times + 40.0)[0], fn(times)[0], atol=1e-12)
    np.testing.assert_allclose(fn(40.0 - 1e-9)[1][:2], fn(1e-9)[1][:2], atol=1e-7)  # C1 (psi rate may jump)
    probe = np.linspace(0.3, 79.7, 211)
    probe = probe[np.abs((probe + 2.0) % 4.0 - 2.0) > 1e-3]  # off the knots (every 4 s)
    np.testing.assert_allclose(fn(probe)[1], central_difference(fn, probe), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(fn(0.0)[0][3:], P.PAPER_SHAPES[0])  # the default shape


def test_a_waypoint_scenario_runs_in_the_env_on_its_grid():
    fn = spline()
    sc = Scenario.from_trajectory("waypoints", fn)  # duration = fn.duration
    assert sc.duration == 28.0
    expected = fn(np.arange(281) * DT)
    env = formation_env.parallel_env(scenario=sc, action_layer="residual")
    env.reset(seed=1)
    while env.agents:
        assert_on_grid(env.core, 0, expected)
        env.step({a: np.zeros(2) for a in env.agents})
    assert env.core.sim.step_count[0] == 280


def test_a_plan_factory_gives_each_formation_its_own_table():
    """Scenario(plan=factory): per-seed random waypoints, tabulated per formation."""
    def factory(seeds, episodes, dt):
        plans = []
        for s, e in zip(seeds, episodes, strict=True):
            rng = np.random.default_rng([int(s), int(e)])
            pts = np.cumsum(rng.uniform(0.5, 1.5, (6, 2)), axis=0)
            fn = P.waypoint_trajectory(np.arange(6) * 4.0, pts)
            plans.append(P.tabulate(fn, 20.0, dt, f"random_{s}"))
        return P.FormationPlan.concatenate(plans)

    sc = Scenario("random_waypoints", plan=factory, duration=20.0)
    venv = make_vec_env(3, scenario=sc, action_layer="velocity")
    venv.seed(0)
    venv.reset()
    core = venv.core
    drive = Driver(core)
    drive.policy.reset()
    for step in range(450):  # 2 episodes and more, with auto-resets
        if step % 37 == 5:
            core.restart(indices=np.array([step % 3]))
            drive.policy.reset(np.array([step % 3]))
        plan = core._plans.plan
        for n in range(3):
            want = plan.tables[n](core.sim.t[n])
            np.testing.assert_array_equal(core.signals["q_des"][n], want[0][0])
        venv.step(drive().reshape(9, 2).astype(np.float32))
    assert len(set(core._plans.plan.family)) == 3
    assert core._plans.table_slots <= 8  # slots reused, not one per episode


# ------------------------------------------------------------------ validation
def bad(change):
    def fn(t):
        q, qd = s_curve(t)
        change(t, q, qd)
        return q, qd
    return fn


def _nan_at(t, q, qd):
    q[23, 1] = np.nan


def _inf_rate(t, q, qd):
    qd[301, 5] = np.inf


def _p_negative(t, q, qd):
    q[t >= 12.0, 3] = -0.1


def _beta_pi(t, q, qd):
    q[t >= 3.5, 5] = np.pi


def _q_zero(t, q, qd):
    q[50, 4] = 0.0


VALIDATION = [
    (lambda t: s_curve(t)[0], "must return \\(q_des, q_des_dot\\)"),
    (lambda t: (s_curve(t)[0][:, :5], s_curve(t)[1]), "q_des must have shape \\(401, 6\\)"),
    (lambda t: (s_curve(t)[0], s_curve(t)[1][:-1]), "q_des_dot must have shape \\(401, 6\\)"),
    (lambda t: (s_curve(t[0])[0], s_curve(t[0])[1]), "shape \\(401, 6\\).*got \\(6,\\)"),
    (lambda t: (np.full((401, 6), "x"), s_curve(t)[1]), "q_des must be numeric"),
    (bad(_nan_at), "q_des yF is nan at t = 2.3 s"),
    (bad(_inf_rate), "q_des_dot betaF is inf at t = 30.1 s"),
    (bad(_p_negative), "shape at t = 12 s .*not a triangle"),
    (bad(_beta_pi), "shape at t = 3.5 s .*not a triangle"),
    (bad(_q_zero), "shape at t = 5 s .*not a triangle"),
]


@pytest.mark.parametrize(("fn", "match"), VALIDATION, ids=[m for _, m in VALIDATION])
def test_bad_user_functions_are_refused_when_tabulated(fn, match):
    with pytest.raises(ConfigError, match=match) as info:
        Scenario.from_trajectory("bad", fn, DURATION)
    assert "\n" not in str(info.value) and "'bad'" in str(info.value)
    with pytest.raises(ConfigError, match=match):
        P.tabulate(fn, DURATION, DT, "bad")


@pytest.mark.parametrize(("make", "match"), [
    (lambda: Scenario.from_trajectory("x", s_curve), "give the duration"),
    (lambda: Scenario.from_trajectory("x", s_curve, -1.0), "duration"),
    (lambda: P.tabulate(s_curve, 10.0, 0.0), "dt"),
    (lambda: P.tabulate("s_curve", 10.0), "callable"),
    (lambda: Scenario("x", plan=P.paper_plan(2)), "one formation"),
    (lambda: Scenario("x", plan=P.paper_plan(), plan_kwargs={"n": 2}), "no keyword"),
    (lambda: Scenario("x", plan=3), "plan factory"),
    (lambda: P.TrajectoryTable(np.zeros((1, 12)), DT), "K >= 1"),
    (lambda: P.waypoint_trajectory([0.0, 2.0, 1.0], np.zeros((3, 2))), "strictly increasing"),
    (lambda: P.waypoint_trajectory([0.0, 1.0], np.zeros((3, 2))), "shape \\(2, 2\\)"),
    (lambda: P.waypoint_trajectory([0.0, 1.0, 2.0], [[0, 0], [1, 0], [2, 1]], closed=True), "closed"),
    (lambda: P.waypoint_trajectory([0.0, 1.0], [[0, 0], [1, 0]], shapes=[[1, 1, 1], [1, 1, 2]]),
     "need shape_times"),
    (lambda: P.waypoint_trajectory([0.0, 1.0], [[0, 0], [1, 0]], shape_times=[0.0],
                                   shapes=[[1, 1, 4.0]]), "keyframe shape 0 .*not a triangle"),
])
def test_bad_configurations_raise_one_line_config_errors(make, match):
    with pytest.raises(ConfigError, match=match) as info:
        make()
    assert "\n" not in str(info.value)


def test_a_stopping_spline_and_a_foreign_grid_are_refused():
    stop = P.waypoint_trajectory([0.0, 5.0, 10.0], [[0, 0], [1, 1], [0, 0]], velocities=np.zeros((3, 2)))
    with pytest.raises(ConfigError, match="waypoint path stops at t = 0 s"):
        Scenario.from_trajectory("stop", stop, 10.0)
    fine = Scenario("fine_grid", plan=P.tabulate(s_curve, 10.0, dt=0.05))
    assert fine.duration == 10.0
    env = formation_env.parallel_env(scenario=fine)  # dt = 0.1
    with pytest.raises(ConfigError, match="tabulated at dt = 0.05 s but the env steps at dt = 0.1 s"):
        env.reset(seed=0)
    env = formation_env.parallel_env(scenario=fine, dt=0.05)
    env.reset(seed=0)
    assert env.max_cycles == 200
    # a TrajectoryTask tabulates afresh for an env of another dt
    env = formation_env.parallel_env(scenario=scenario(), dt=0.05)
    env.reset(seed=0)
    assert env.max_cycles == 800
    for _ in range(3):
        env.step({a: np.zeros(2) for a in env.agents})
    expected = s_curve(np.arange(801) * 0.05)
    np.testing.assert_array_equal(env.core.signals["q_des"][0], expected[0][3])

    def wrong_size(seeds, episodes, dt):
        return P.tabulate(s_curve, 10.0, dt)

    with pytest.raises(ConfigError, match="plan factory must return a FormationPlan of 2 formations"):
        make_vec_env(2, scenario=Scenario("w", plan=wrong_size)).reset()


def test_randomization_still_applies_to_a_user_scenario():
    sc = scenario(randomization=Randomization(theta_scale=0.4, init_offset=(0.1, 0.1, 0.1)))
    a = formation_env.parallel_env(scenario=sc)
    b = formation_env.parallel_env(scenario=scenario())
    a.reset(seed=4)
    b.reset(seed=4)
    assert not np.array_equal(a.core.sim.theta, b.core.sim.theta)
    assert not np.array_equal(a.core.signals["pose"], b.core.signals["pose"])
    np.testing.assert_array_equal(a.core.signals["q_des"], b.core.signals["q_des"])


def test_the_example_runs():
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "custom_trajectory.py")],
                         capture_output=True, text=True, timeout=300, cwd=ROOT, check=True)
    assert "IAE_P = " in out.stdout and "IAE_S = " in out.stdout
    iae_p = float(out.stdout.split("IAE_P = ")[1].split(",")[0])
    assert 0.0 < iae_p < 5.0
