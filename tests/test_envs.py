"""The RL faces against the official checkers, SB3 training determinism, the paper's
baseline through the env, and bad input."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from api_battery import check_every_face
from pettingzoo.test import max_cycles_test, render_test

import formation_env
from baselines.policy import BaselinePolicy
from baselines.reproduce import run_paper
from formation_env import ConfigError, InputError
from formation_env.envs.sb3 import make_vec_env

LAYERS = ("velocity", "compensation", "residual")
SCENARIOS = ("paper", "train", "test_payload")

warnings.filterwarnings("ignore", message="ignoring unknown reset option")


@pytest.mark.parametrize("layer", LAYERS)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pettingzoo_and_gymnasium_checkers(layer, scenario):
    check_every_face({"action_layer": layer, "scenario": scenario})


def test_max_cycles_and_render():
    max_cycles_test(formation_env)
    render_test(lambda render_mode: formation_env.env(render_mode=render_mode))
    env = gym.make("formation_env/Formation-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert formation_env.parallel_env().metadata["is_parallelizable"]


@pytest.mark.parametrize("method", ["none", "fixed", "adaptive"])
def test_baseline_through_the_velocity_layer_reproduces_table_i(method):
    expected = run_paper()[method].metrics
    env = formation_env.parallel_env(action_layer="velocity")
    env.reset(seed=0)
    policy = BaselinePolicy(env.core, method)
    policy.reset()
    steps = 0
    while env.agents:
        _, _, _, trunc, infos = env.step(policy.parallel_actions())
        steps += 1
    assert steps == 600 and trunc["robot_0"]
    got = infos["robot_0"]["episode_metrics"]
    for key, value in expected.items():
        assert got[key] == pytest.approx(value, rel=1e-9), key
    # a zero residual on the same compensator is exactly the baseline
    env = formation_env.parallel_env(action_layer="residual", residual_base=method)
    env.reset(seed=0)
    while env.agents:
        _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert infos["robot_0"]["episode_metrics"]["IAE_P"] == pytest.approx(expected["IAE_P"], rel=1e-9)


def test_vec_env_follows_dummy_vec_env_conventions():
    venv = make_vec_env(2, scenario="train", action_layer="compensation", max_cycles=5)
    venv.seed(11)
    obs = venv.reset()
    assert obs.shape == (6, 29) and obs.dtype == np.float32
    for _ in range(5):
        obs, rew, done, infos = venv.step(np.zeros((6, 2), np.float32))
        assert rew.shape == (6,) and np.isfinite(rew).all()
    assert done.all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == (29,)
        assert not np.array_equal(info["terminal_observation"], obs[i])  # obs is after reset
    assert len(venv.reset_infos) == 6


def test_vec_env_formation_k_equals_a_single_env_seeded_s_plus_k():
    venv = make_vec_env(4, scenario="train", action_layer="residual")
    venv.seed(100)
    obs = venv.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (30, 12, 2)).astype(np.float32)
    vec_obs = [obs]
    for a in actions:
        vec_obs.append(venv.step(a)[0])
    for k in (0, 3):
        env = formation_env.parallel_env(scenario="train", action_layer="residual")
        single = [np.stack(list(env.reset(seed=100 + k)[0].values()))]
        for a in actions:
            o = env.step({f"robot_{i}": a[3 * k + i] for i in range(3)})[0]
            single.append(np.stack(list(o.values())))
        np.testing.assert_array_equal(np.stack(single), np.stack(vec_obs)[:, 3 * k:3 * k + 3])


def test_vec_env_eval_seed_repeats_the_same_episodes():
    venv = make_vec_env(2, scenario="train", eval_seed=5)
    first = venv.reset()
    for _ in range(3):
        venv.step(np.zeros((6, 2), np.float32))
    np.testing.assert_array_equal(venv.reset(), first)
    plain = make_vec_env(2, scenario="train")
    plain.seed(5)
    assert np.array_equal(plain.reset(), first) and not np.array_equal(plain.reset(), first)


def _ppo_params(seed):
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    venv = make_vec_env(2, scenario="train", action_layer="residual", max_cycles=50)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=96, n_epochs=2, seed=seed, device="cpu")
    model.learn(2048)
    return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])


def test_ppo_on_the_vec_env_is_deterministic_given_its_seed():
    a, b, c = _ppo_params(5), _ppo_params(5), _ppo_params(6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_supersuit_route_works_and_its_known_pitfalls_hold():
    """What users try first. It trains; but PPO(seed=...) fails on it and time-outs come
    back without TimeLimit.truncated (so PPO treats them as terminal): the reasons for the
    native make_vec_env. If SuperSuit fixes either, this test says so."""
    import supersuit as ss
    from stable_baselines3 import PPO

    def make(max_cycles):
        venv = ss.pettingzoo_env_to_vec_env_v1(
            formation_env.parallel_env(action_layer="residual", max_cycles=max_cycles))
        return ss.concat_vec_envs_v1(venv, 2, num_cpus=0, base_class="stable_baselines3")

    venv = make(40)
    assert venv.num_envs == 6
    PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, device="cpu").learn(192)
    with pytest.raises(AttributeError, match="seed"):
        PPO("MlpPolicy", make(40), seed=0, device="cpu")
    venv = make(3)
    venv.reset()
    for _ in range(3):
        _, _, done, infos = venv.step(np.zeros((6, 2), np.float32))
    assert done.all() and "TimeLimit.truncated" not in infos[0]


@pytest.mark.parametrize("layer", LAYERS)
def test_fuzz_random_and_extreme_actions_never_give_nan(layer):
    venv = make_vec_env(8, scenario="train", action_layer=layer, max_cycles=300)
    venv.seed(3)
    venv.reset()
    rng = np.random.default_rng(1)
    for k in range(1500):
        if k % 3 == 0:
            a = rng.choice([-1.0, 1.0], (24, 2))
        else:
            a = rng.normal(0, 3, (24, 2))  # out of range: clipped
        obs, rew, done, infos = venv.step(a.astype(np.float32))
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
        for info in infos:
            if "terminal_observation" in info:
                assert np.isfinite(info["terminal_observation"]).all()


def test_bad_input_raises_clear_errors():
    env = formation_env.parallel_env()
    env.reset(seed=0)
    with pytest.raises(InputError, match="shape \\(2,\\)"):
        env.step({a: np.zeros(3) for a in env.agents})
    with pytest.raises(InputError, match="NaN or inf"):
        env.step({a: np.array([np.nan, 0.0]) for a in env.agents})
    with pytest.raises(InputError, match="exactly the keys"):
        env.step({"robot_0": np.zeros(2)})
    with pytest.raises(ConfigError, match="unknown scenario 'mars'.*paper"):
        formation_env.parallel_env(scenario="mars")
    with pytest.raises(ConfigError, match="unknown action_layer"):
        formation_env.parallel_env(action_layer="torque")
    with pytest.raises(ConfigError, match="unknown argument.*colour"):
        formation_env.parallel_env(colour="red")
    with pytest.raises(ConfigError, match="render_mode"):
        formation_env.parallel_env(render_mode="ansi")
    genv = gym.make("formation_env/Formation-v0")
    genv.reset(seed=0)
    with pytest.raises(InputError, match="shape \\(6,\\)"):
        genv.step(np.zeros(2))
    venv = make_vec_env(2)
    venv.reset()
    with pytest.raises(InputError, match="shape \\(6, 2\\)"):
        venv.step(np.zeros((2, 2)))
    with pytest.raises(ConfigError, match="unknown scenario"):
        env.reset(options={"scenario": "mars"})


def test_reward_is_the_negative_iae_when_only_formation_terms_count():
    from formation_env.envs.core import RewardWeights

    weights = RewardWeights(velocity=0.0, effort=0.0)
    env = formation_env.parallel_env(action_layer="residual", reward=weights)
    env.reset(seed=0)
    total = np.zeros(3)
    while env.agents:
        _, rewards, _, _, infos = env.step({a: np.full(2, 0.3) for a in env.agents})
        r = np.array([rewards[a] for a in sorted(rewards)])
        assert r[0] == r[1] == r[2]  # formation terms are shared
        total += r
    m = infos["robot_0"]["episode_metrics"]
    np.testing.assert_allclose(total, -(m["IAE_P"] + m["IAE_S"]), rtol=1e-12)
    env = formation_env.parallel_env(action_layer="residual")  # default: own tracking terms
    env.reset(seed=0)
    _, rewards, _, _, _ = env.step({"robot_0": np.zeros(2), "robot_1": np.ones(2), "robot_2": -np.ones(2)})
    assert len(set(rewards.values())) == 3


def test_reset_option_switches_scenario():
    env = formation_env.parallel_env()
    env.reset(seed=0, options={"scenario": "test_payload"})
    assert env.core.scenario.name == "test_payload"
    assert env.core.sim._ep.payload_at[0] > 0


@pytest.mark.parametrize("layer", LAYERS)
def test_a_formation_does_not_notice_when_the_others_reset(layer):
    """Partial resets touch only the reset formations: the differentiator and the adaptive
    estimates of the others are not re-run (they once were, and v_d_dot became 0)."""
    rng = np.random.default_rng(1)
    actions = rng.uniform(-0.2, 0.2, (40, 9, 2)).astype(np.float32)
    runs = []
    for reset_at in (None, 7, 23):
        venv = make_vec_env(3, scenario="train", action_layer=layer)
        venv.seed(3)
        venv.reset()
        seen = []
        for t, a in enumerate(actions):
            if t == reset_at:
                venv.core.restart(indices=np.array([0]))
            seen.append(venv.step(a)[0][3:])  # formations 1 and 2
        runs.append(np.stack(seen))
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0], runs[2])


def test_a_rejected_action_changes_nothing():
    env = formation_env.parallel_env(action_layer="residual")
    obs, _ = env.reset(seed=2)
    state = env.core.sim._state.copy()
    bad = {a: np.array([0.1, np.inf], np.float32) for a in env.agents}
    with pytest.raises(InputError, match="NaN or inf"):
        env.step(bad)
    np.testing.assert_array_equal(env.core.sim._state, state)
    assert env.core.sim.step_count[0] == 0
    good = {a: np.zeros(2, np.float32) for a in env.agents}
    fresh = formation_env.parallel_env(action_layer="residual")
    fresh.reset(seed=2)
    np.testing.assert_array_equal(np.stack(list(env.step(good)[0].values())),
                                  np.stack(list(fresh.step(good)[0].values())))


def test_sb3_wrappers_read_the_vec_env_infos():
    """Unfinished slots share one empty info dict per step (cheaper than 3 N fresh ones):
    SB3's wrappers must still see episodes end, and never write into the shared dict."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    venv = VecNormalize(VecMonitor(make_vec_env(2, max_cycles=4)))
    venv.seed(0)
    venv.reset()
    for _ in range(3):
        _, _, done, infos = venv.step(np.zeros((6, 2), np.float32))
        assert not done.any() and all(info == {} for info in infos)
    _, _, done, infos = venv.step(np.zeros((6, 2), np.float32))
    assert done.all()
    assert all(info["episode"]["l"] == 4 for info in infos)
    assert all(np.isfinite(info["terminal_observation"]).all() for info in infos)
