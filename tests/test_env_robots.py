"""``num_robots`` R on every face (issue 15): the official checkers at R = 4, 5 and 7, the
compiled step's R-robot numbers against the numpy reference of the scheme (geometry.cluster,
control.law with the explicit J_n^-1 matrix, reproduce.simulate), and the errors for what
R > 3 does not support. R = 3 itself is the suites of test_envs.py and the fingerprint of
scripts/env_fingerprint.py (unchanged numbers)."""

import types
import warnings

import gymnasium as gym
import numpy as np
import pytest
from api_battery import check_every_face
from pettingzoo.test import max_cycles_test, render_test

import formation_env
from baselines.paper_config import PaperSettings
from baselines.policy import BaselinePolicy
from baselines.reproduce import simulate
from formation_env import ConfigError, InputError, geometry
from formation_env.control.law import FormationController, robot_velocities
from formation_env.envs.core import DEFAULT_KAPPA
from formation_env.envs.sb3 import make_vec_env
from formation_env.envs.scenarios import Scenario

warnings.filterwarnings("ignore", message="ignoring unknown reset option")

LAYERS = ("velocity", "compensation", "residual", "control", "planning")


@pytest.mark.parametrize("layer", LAYERS)
@pytest.mark.parametrize(("robots", "scenario"), [(4, "paper"), (4, "train"), (7, "train"),
                                                  (4, "train_obstacles"), (7, "corridor")])
def test_checkers_pass_for_r_robots(layer, robots, scenario):
    check_every_face({"action_layer": layer, "scenario": scenario, "num_robots": robots}, parallel_cycles=60,
                     aec_cycles=15)


def test_reactive_planner_and_shape_schedule_checkers_pass_for_r_robots():
    polygon = geometry.regular_polygon(5, 0.5 / np.sin(np.pi / 5), spread=True)
    schedule = {"times": [3.0], "shapes": [polygon, geometry.wedge(5, 1.0, 0.5)], "transition": 2.0}
    check_every_face({"action_layer": "residual", "scenario": "gap", "online_planner": "reactive",
                      "num_robots": 5, "formation_shape": schedule}, parallel_cycles=60, aec_cycles=15)
    check_every_face({"action_layer": "planning", "scenario": "train", "num_robots": 5,
                      "formation_shape": schedule}, parallel_cycles=60, aec_cycles=15)


@pytest.mark.parametrize(("robots", "layer"), [(4, "velocity"), (5, "residual"), (7, "planning")])
def test_max_cycles_for_r_robots(robots, layer):
    module = types.SimpleNamespace(
        parallel_env=lambda **kw: formation_env.parallel_env(num_robots=robots, action_layer=layer, **kw),
        env=lambda **kw: formation_env.env(num_robots=robots, action_layer=layer, **kw))
    max_cycles_test(module)


def test_render_for_r_robots():
    render_test(lambda render_mode: formation_env.env(render_mode=render_mode, num_robots=5))
    env = gym.make("formation_env/Formation-v0", render_mode="rgb_array", num_robots=6, scenario="train")
    env.reset(seed=0)
    first = env.render()
    for _ in range(5):
        env.step(env.action_space.sample())
    assert first.shape == env.render().shape and first.dtype == np.uint8
    assert env.observation_space.shape == (6 * env.unwrapped.core.obs_dim,)
    assert env.action_space.shape == (12,)


def _kernel_vs_numpy(core):
    """The kernel's signals of formation 0 against the numpy reference of each equation."""
    s = core.signals
    pose = s["pose"][0]
    r = core.num_robots
    # eqs. 3-4 and the followers' frame: geometry.cluster.forward_n
    np.testing.assert_allclose(s["q"][0], geometry.forward_n(pose[:, :2].reshape(-1), check=False),
                               rtol=0, atol=1e-12)
    # the plan: the triangle's path and the held R-robot shape
    q_des, q_des_dot = core._plan_at(core.sim.t)
    np.testing.assert_array_equal(s["q_des"], q_des)
    np.testing.assert_array_equal(s["q_des_dot"], q_des_dot)
    np.testing.assert_allclose(s["q_des"][0, 6:], core._shape[3:], rtol=0, atol=0)
    # eq. 6 and J_n^-1 (the explicit matrix of geometry.inverse_jacobian_n) then eq. 2
    ctrl = FormationController(DEFAULT_KAPPA)
    q_dot_ref = ctrl(s["q"], s["q_des"], s["q_des_dot"])
    v_d = robot_velocities(s["q"], q_dot_ref, s["pose"][..., 2], core.robot.a)
    np.testing.assert_allclose(s["v_d"], v_d, rtol=0, atol=1e-12)
    # the observation's own position error of each robot, in its frame: the desired points
    # of geometry.cluster.inverse_n
    x_des = geometry.inverse_n(s["q_des"][0], check=False).reshape(r, 2)
    d = x_des - pose[:, :2]
    c, sn = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    own = np.stack([c * d[:, 0] + sn * d[:, 1], -sn * d[:, 0] + c * d[:, 1]], -1)
    np.testing.assert_allclose(core.obs[0, :, 12:14], np.clip(own, -10, 10), rtol=0, atol=1e-5)
    # robot id: the triangle's one-hot, the followers all zero (the layout does not grow)
    ids = np.zeros((r, 3), np.float32)
    ids[np.arange(3), np.arange(3)] = 1.0
    np.testing.assert_array_equal(core.obs[0, :, 18:21], ids)


@pytest.mark.parametrize("robots", [4, 7])
def test_compiled_step_matches_the_numpy_scheme(robots):
    env = formation_env.parallel_env(num_robots=robots, action_layer="compensation", scenario="train")
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    _kernel_vs_numpy(env.core)
    for _ in range(25):
        env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        _kernel_vs_numpy(env.core)
    assert env.core.signals["q_err"].shape == (1, 2 * robots)
    # the reward's formation terms are e_P + e_S of all 2R entries
    rewards = formation_env.parallel_env(num_robots=robots, action_layer="residual", scenario="train",
                                         reward={"velocity": 0.0, "effort": 0.0})
    rewards.reset(seed=3)
    _, r, _, _, _ = rewards.step({a: np.zeros(2) for a in rewards.agents})
    q_err = rewards.core.signals["q_err"][0]
    e = np.linalg.norm(q_err[:3]) + np.linalg.norm(q_err[3:])  # e_S: the followers' d_k too
    assert list(r) == rewards.agents
    np.testing.assert_allclose(list(r.values()), -0.1 * e, rtol=1e-12)


def test_r_robots_reproduce_the_numpy_closed_loop():
    """The paper's scheme for 4 robots through the env (the adaptive compensator under a
    zero residual; the baseline policy at the velocity layer) equals baselines.reproduce's
    numpy simulation of it (MultiLayerController, J_n^-1 as a matrix) on the paper's path."""
    shape = geometry.wedge(4, 1.0, np.deg2rad(60.0))
    expected = simulate("adaptive", PaperSettings(), shape).metrics
    env = formation_env.parallel_env(num_robots=4, formation_shape=shape, action_layer="residual")
    env.reset(seed=0)
    while env.agents:
        _, _, _, trunc, infos = env.step({a: np.zeros(2) for a in env.agents})
    got = infos["robot_0"]["episode_metrics"]
    assert trunc["robot_3"]
    for key in ("IAE_P", "IAE_S", "ITAE_P", "ITAE_S"):
        assert got[key] == pytest.approx(expected[key], rel=1e-8), key
    env = formation_env.parallel_env(num_robots=4, formation_shape=shape, action_layer="velocity")
    env.reset(seed=0)
    policy = BaselinePolicy(env.core, "adaptive")
    policy.reset()
    while env.agents:
        _, _, _, _, infos = env.step(policy.parallel_actions())
    for key in ("IAE_P", "IAE_S"):
        assert infos["robot_0"]["episode_metrics"][key] == pytest.approx(expected[key], rel=1e-8), key


@pytest.mark.parametrize(("side", "transition"), [(0.7, 0.0), (1.0, 10.0)])
def test_an_r_robot_shape_schedule_reproduces_the_numpy_closed_loop(side, transition):
    """formation_shape as a schedule (the paper's change for 5 robots: polygon, wedge from
    14 s to 46 s, polygon; steps or 10 s smoothsteps) through the env equals
    baselines.reproduce's numpy loop on ClusterPlan.scheduled (the followers' d_k blended
    with the triangle's shape), and the references follow the schedule. (Steps with 1 m
    sides make two robots collide after the first switch: the env ends that episode.)"""
    from formation_env.planning import ClusterPlan, paper_plan
    from formation_env.planning.shapes import PAPER_SWITCH_TIMES

    polygon = geometry.regular_polygon(5, side / (2 * np.sin(np.pi / 5)))
    shapes = [polygon, geometry.wedge(5, side, np.pi / 12), polygon]
    expected = simulate("adaptive", PaperSettings(),
                        ClusterPlan.scheduled(paper_plan(1), PAPER_SWITCH_TIMES, shapes, transition))
    schedule = {"times": list(PAPER_SWITCH_TIMES), "shapes": shapes, "transition": transition}
    env = formation_env.parallel_env(num_robots=5, formation_shape=schedule, action_layer="residual")
    env.reset(seed=0)
    q_des = []
    while env.agents:
        _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
        q_des.append(env.core.signals["q_des"][0].copy())
    got = infos["robot_0"]["episode_metrics"]
    for key in ("IAE_P", "IAE_S", "ITAE_P", "ITAE_S"):
        assert got[key] == pytest.approx(expected.metrics[key], rel=1e-8), key
    q_des = np.array(q_des)  # the references at t = k Ts, k = 1..: the wedge in the middle
    np.testing.assert_allclose(q_des[300, 3:], shapes[1], atol=1e-12)
    np.testing.assert_allclose(q_des[-1, 3:], shapes[2], atol=1e-12)
    np.testing.assert_allclose(q_des, np.array(expected.q_des)[1:len(q_des) + 1], atol=1e-9)


def test_bad_shape_schedules_are_clear_errors():
    polygon = geometry.regular_polygon(4, 1.0)
    for bad, match in (({"times": [1.0], "shapes": [polygon]}, "must be 2 rows"),
                       ({"times": [2.0, 1.0], "shapes": [polygon] * 3}, "must be sorted"),
                       ({"shapes": [polygon], "speed": 1}, "takes the keys times, shapes, transition"),
                       ({"times": [1.0], "shapes": [polygon, _beside(polygon, 0, 0.0)]}, "coincide"),
                       ({"times": [1.0], "shapes": [polygon, polygon], "transition": -1}, "transition")):
        with pytest.raises(ConfigError, match=match):
            formation_env.parallel_env(num_robots=4, formation_shape=bad)


def test_vec_env_slots_and_batch_independence_for_r_robots():
    venv = make_vec_env(3, num_robots=5, scenario="train", action_layer="residual")
    assert venv.num_envs == 15
    venv.seed(7)
    obs = venv.reset()
    actions = np.random.default_rng(1).uniform(-1, 1, (20, 15, 2)).astype(np.float32)
    seen = [obs]
    for a in actions:
        seen.append(venv.step(a)[0])
    one = make_vec_env(1, num_robots=5, scenario="train", action_layer="residual")
    one.seed(9)  # formation 2 of the batch: seed 7 + 2
    alone = [one.reset()]
    for a in actions:
        alone.append(one.step(a[10:15])[0])
    np.testing.assert_array_equal(np.stack(alone), np.stack(seen)[:, 10:15])


def _beside(shape, i, dx):
    """``shape`` (4 robots) with robot 4's place dx [m] to the right of robot i's (0-based)."""
    x = geometry.inverse_n(np.r_[0.0, 0.0, 0.0, shape], check=False).reshape(4, 2)  # psiF = 0: the
    return np.r_[shape[:3], x[i] - x[:3].mean(axis=0) + (dx, 0.0)]  # frame is the world's


def test_collision_among_followers_ends_the_episode():
    close = _beside(geometry.regular_polygon(4, 1.0), 2, 0.25)
    env = formation_env.parallel_env(num_robots=4, formation_shape=close, collision_distance=0.3,
                                     action_layer="residual")
    env.reset(seed=0)
    x = geometry.inverse_n(env.core.signals["q_des"][0], check=False).reshape(4, 2)
    gaps = {(i, j): np.linalg.norm(x[i] - x[j]) for i in range(4) for j in range(i + 1, 4)}
    assert min(gaps.values()) < 0.3 and min(gaps, key=gaps.get)[1] == 3  # a follower's pair
    _, _, term, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert term["robot_0"] and infos["robot_0"]["episode_metrics"]["collision"]


def test_what_r_robots_do_not_support_is_a_clear_error():
    with pytest.raises(ConfigError, match="num_robots must be >= 3"):
        formation_env.parallel_env(num_robots=2)
    with pytest.raises(ConfigError, match="num_robots"):
        formation_env.parallel_env(num_robots=True)
    with pytest.raises(ConfigError, match="'scheduled' is the scenes' timed shape change"):
        formation_env.parallel_env(num_robots=4, scenario="corridor", online_planner="scheduled")
    with pytest.raises(ConfigError, match="7 values"):
        formation_env.parallel_env(num_robots=5, formation_shape=geometry.regular_polygon(4, 1.0))
    with pytest.raises(ConfigError, match="num_robots > 3"):
        formation_env.parallel_env(formation_shape=geometry.regular_polygon(3, 1.0))
    with pytest.raises(ConfigError, match="coincide"):
        formation_env.parallel_env(num_robots=4,
                                   formation_shape=_beside(geometry.regular_polygon(4, 1.0), 0, 0.0))
    with pytest.raises(ConfigError, match="describes 3 robots but num_robots is 4"):
        formation_env.parallel_env(num_robots=4, robot=["pioneer2"] * 3)
    with pytest.raises(ConfigError, match="give 1 name or 4"):
        formation_env.parallel_env(num_robots=4, scenario="test_robots")
    env = formation_env.parallel_env(num_robots=4)
    env.reset(seed=0)
    with pytest.raises(InputError, match="exactly the keys"):
        env.step({"robot_0": np.zeros(2)})
    with pytest.raises(ConfigError, match="give 1 name or 4"):
        env.core.set_scenario("test_robots")
    assert env.core.scenario.name == "paper"
    # a tabulated trajectory gives the triangle only: refused at the reset, nothing changed
    def line(t):
        q = np.stack([0.1 * t, 0 * t, 0 * t, 1 + 0 * t, 1 + 0 * t, np.pi / 3 + 0 * t], -1)
        q_dot = np.zeros_like(q)
        q_dot[:, 0] = 0.1
        return q, q_dot

    custom = Scenario.from_trajectory("line", line, duration=5.0)
    core = env.core

    def snapshot():
        ep = core.sim._ep
        return [a.copy() for a in (*core._plans.arrays, core.sim._state, ep.episode, ep.seed, ep.theta)]

    before = snapshot()
    for bad, match in ((custom, "tabulated"), ("train_robots", "give 1 name or 4")):
        with pytest.raises(ConfigError, match=match):  # as a reset option: refused before any change
            env.reset(seed=1, options={"scenario": bad})
        with pytest.raises(ConfigError, match=match):  # set now, not failing at every later reset
            core.set_scenario(bad)
        for a, b in zip(before, snapshot(), strict=True):
            np.testing.assert_array_equal(a, b)
        assert core.scenario.name == "paper"


def test_compensators_for_r_robots():
    """The placeholder of "none" fits any R; a compensator with estimates for 3 robots does
    not fit 4 (a ConfigError at construction, not a wrong-sized record)."""
    from formation_env.compensation import FixedCompensation

    for layer in ("residual", "control"):
        env = formation_env.parallel_env(num_robots=4, action_layer=layer, residual_base="none")
        env.reset(seed=0)
        env.step({a: np.zeros(2) for a in env.agents})
    theta = formation_env.RobotParams().theta
    with pytest.raises(ConfigError, match="estimates for 3 robots, the formation has 4"):
        formation_env.parallel_env(num_robots=4, action_layer="residual",
                                   residual_base=FixedCompensation(theta))
    env = formation_env.parallel_env(num_robots=4, action_layer="residual",
                                     residual_base=FixedCompensation(theta[0], num_robots=4))
    env.reset(seed=0)


def test_large_formations_on_train_do_not_end_at_once():
    """With R1's neighbours as the leading triangle (flat at large R), train's start offsets
    turned the measured triangle's heading, and so every follower's d_k, past the
    divergence bound: every episode at R = 12 ended at step 1. The default shape's spread
    triangle keeps them going."""
    venv = make_vec_env(8, num_robots=12, scenario="train", action_layer="residual")
    venv.seed(0)
    venv.reset()
    for _ in range(10):
        _, _, done, _ = venv.step(np.zeros((96, 2), np.float32))
        assert not done.any()


def test_r3_explicit_is_the_default_env():
    a = formation_env.parallel_env(scenario="train")
    b = formation_env.parallel_env(scenario="train", num_robots=3)
    oa, ob = a.reset(seed=4)[0], b.reset(seed=4)[0]
    for _ in range(20):
        act = {k: np.full(2, 0.3) for k in a.agents}
        oa, ob = a.step(act)[0], b.step(act)[0]
    for k in oa:
        np.testing.assert_array_equal(oa[k], ob[k])


def test_step_records_refuse_arrays_of_another_robot_count():
    """The step indexes every array with the robots' state's (N, R), unchecked: a record
    built from an array of another count (once: the v_d history of 3 robots under 4) would
    write out of bounds, so StepRecords refuses it, naming the field."""
    from formation_env.envs import kernels as k

    core = formation_env.parallel_env(num_robots=4, action_layer="compensation").core
    core.reset(seed=0)
    rec = core.records
    control = rec.control._replace(prev_v_d=np.zeros((1, 3, 2)))
    with pytest.raises(ValueError, match="Control.prev_v_d .* 1 formations of 4 robots"):
        k.StepRecords(rec.config, rec.robots, rec.plans, control, rec.compensation, rec.signals, rec.outputs,
                      rec.world)
    plans = rec.plans._replace(followers=np.zeros((1, 1, 4)))
    with pytest.raises(ValueError, match="Plans.followers"):
        k.StepRecords(rec.config, rec.robots, plans, rec.control, rec.compensation, rec.signals, rec.outputs,
                      rec.world)


def test_an_r_robot_policy_trains_records_its_count_and_evaluates_on_it(tmp_path):
    """The observation's size does not tell R: the sidecar must, or a 6-robot policy would
    be evaluated on triangles without a word."""
    import json

    from agents.benchmark import run_benchmark
    from agents.evaluation import PolicySpec, load_method, read_sidecar, rollout
    from agents.train import TrainConfig, train
    from formation_env.cli import UsageError

    cfg = TrainConfig(layer="residual", num_robots=6, timesteps=1536, num_envs=2, eval_every=1536,
                      eval_episodes=1, checkpoints=0, algo_kwargs={"n_steps": 128, "batch_size": 384})
    best = train(cfg, tmp_path, ["--num-robots", "6"])
    meta = json.loads(best.with_suffix(".json").read_text())
    assert meta["config"]["num_robots"] == 6 and read_sidecar(best.with_suffix(".json")).num_robots == 6
    method = load_method(str(best))
    assert method.env_kwargs["num_robots"] == 6
    out = rollout(method, "test_noise", num_seeds=1)
    assert np.isfinite(out["IAE_P"]).all()
    with pytest.raises(UsageError, match="--num-robots 4 contradicts sidecar"):
        load_method(str(best), given=PolicySpec(num_robots=4))
    # the baselines run at the robot count asked (evaluate adaptive --num-robots 6), only that
    six = load_method("adaptive", given=PolicySpec(num_robots=6))
    assert six.env_kwargs["num_robots"] == 6 and "num_robots" not in load_method("adaptive").env_kwargs
    assert rollout(six, "paper", num_seeds=1)["IAE_S"] != rollout(load_method("adaptive"), "paper",
                                                                   num_seeds=1)["IAE_S"]
    with pytest.raises(UsageError, match="--layer: for a policy zip; adaptive is a baseline"):
        load_method("adaptive", given=PolicySpec(num_robots=6, layer="residual"))
    with pytest.raises(UsageError, match="different robot counts"):
        run_benchmark({"adaptive": "adaptive", "r6": method}, scenarios=["paper"], num_seeds=1)
    bad = dict(meta, config=dict(meta["config"], num_robots=2))
    best.with_suffix(".json").write_text(json.dumps(bad))
    with pytest.raises(UsageError, match='"num_robots" must be an integer >= 3'):
        load_method(str(best))
