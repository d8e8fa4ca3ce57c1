"""Ecosystem fit: the registered Gymnasium ids, SB3 episode statistics without wrappers, the
curriculum switch through the VecEnv, the rl-zoo3 hyperparameter file, video recording and
the licence. The rl-zoo3 run and the video need the ``zoo`` / ``video`` extras and are
skipped, saying so, without them."""

from __future__ import annotations

import ast
import importlib.util
import inspect
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium.utils.env_checker import check_env
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecMonitor

import formation_env
from formation_env import ConfigError, InputError
from formation_env.envs.gym_env import FormationGymEnv
from formation_env.envs.sb3 import make_vec_env

ROOT = Path(__file__).resolve().parents[1]
ZOO_FILE = ROOT / "agents" / "zoo" / "formation.yml"
IDS = tuple(formation_env.GYM_IDS)


# ---------------------------------------------------------------- registered ids
def test_import_registers_every_id_without_heavy_imports():
    code = ("import sys, formation_env, gymnasium as gym; "
            "print([gym.spec(i).max_episode_steps for i in formation_env.GYM_IDS]); "
            "print(sorted(m for m in ('torch', 'stable_baselines3', 'pettingzoo', 'numba', 'matplotlib', "
            "'formation_env.envs.gym_env', 'formation_env.envs.core') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    steps, heavy = out.stdout.strip().splitlines()
    assert steps == "[600, 600, 600, 600, 800]" and heavy == "[]"
    assert set(IDS) == {"formation_env/Formation-v0", "formation_env/FormationVelocity-v0",
                        "formation_env/FormationCompensation-v0", "formation_env/FormationResidual-v0",
                        "formation_env/FormationPlanning-v0"}


@pytest.mark.parametrize("env_id", IDS)
def test_registered_id_passes_check_env_and_has_its_set_up(env_id):
    env = gym.make(env_id)
    core = env.unwrapped.core
    expected = {"scenario": "paper", "action_layer": "velocity", **formation_env.GYM_IDS[env_id]}
    assert (core.scenario.name, core.action_layer) == (expected["scenario"], expected["action_layer"])
    # the TimeLimit and the env's own truncation agree for every registered set-up
    assert env.spec.max_episode_steps == core.max_cycles == (800 if "Planning" in env_id else 600)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)  # the made env: only the "it is wrapped" notice
    assert all("different from the unwrapped version" in str(w.message) for w in caught), caught


@pytest.mark.parametrize("env_id", IDS)
def test_make_vec_sync_steps_and_auto_resets(env_id):
    venv = gym.make_vec(env_id, num_envs=2, max_cycles=3)
    assert isinstance(venv, gym.vector.SyncVectorEnv)  # the default mode for these ids
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (2, venv.single_observation_space.shape[0])
    venv.action_space.seed(0)
    truncs = []
    for _ in range(3):
        obs, rew, term, trunc, _ = venv.step(venv.action_space.sample())
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
        truncs.append(trunc | term)
    assert [t.all() for t in truncs] == [False, False, True]  # our max_cycles ends the episode
    venv.close()


def _rollout(env: gym.Env, seed: int, steps: int) -> tuple[list, list]:
    obs, _ = env.reset(seed=seed)
    trace, ends = [obs], []
    for t in range(steps):
        obs, rew, term, trunc, info = env.step(np.zeros(6, np.float32))
        trace += [obs, rew]
        if term or trunc:
            ends.append((t + 1, term, trunc, "episode_metrics" in info))
            break
    return trace, ends


def test_time_limit_and_env_truncation_end_the_episode_at_the_same_step():
    """The made env (TimeLimit 600) and the bare env (max_cycles 600) give the same episode,
    ended at step 600 by the env itself (episode_metrics present), not cut by the wrapper."""
    made = gym.make("formation_env/FormationResidual-v0", scenario="paper")  # a = 0: baseline, no failure
    bare = FormationGymEnv(scenario="paper", action_layer="residual")
    a, ends_a = _rollout(made, 3, 700)
    b, ends_b = _rollout(bare, 3, 700)
    assert ends_a == ends_b == [(600, False, True, True)]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    # a shorter max_cycles: the env truncates first, the TimeLimit never acts
    short = gym.make("formation_env/FormationResidual-v0", scenario="paper", max_cycles=50)
    _, ends = _rollout(short, 3, 700)
    assert ends == [(50, False, True, True)]


# ---------------------------------------------------------------- episode statistics
def test_vec_env_reports_each_slots_own_return_and_length():
    """Formations that fail at different steps (a tight divergence bound, random actions):
    every finished slot reports its own return, summed by hand as VecMonitor does (float32),
    and its length; the existing keys stay; the unfinished slots' infos stay empty."""
    venv = make_vec_env(6, scenario="train", action_layer="velocity", max_cycles=25, divergence_error=0.6)
    with pytest.warns(UserWarning, match="already wrapped with a `Monitor`"):  # SB3: double monitoring
        twin = VecMonitor(make_vec_env(6, scenario="train", action_layer="velocity", max_cycles=25,
                                       divergence_error=0.6))
    venv.seed(1)
    twin.seed(1)
    venv.reset()
    twin.reset()
    rng = np.random.default_rng(0)
    by_hand = np.zeros(venv.num_envs, np.float32)
    steps = np.zeros(venv.num_envs, int)
    lengths, last_t, distinct = set(), 0.0, 0
    for _ in range(60):
        actions = rng.uniform(-1, 1, (venv.num_envs, 2)).astype(np.float32)
        _, rewards, dones, infos = venv.step(actions)
        _, _, _, twin_infos = twin.step(actions)
        by_hand += rewards
        steps += 1
        for i in range(venv.num_envs):
            if not dones[i]:
                assert infos[i] == {}
                continue
            ep = infos[i]["episode"]
            assert set(infos[i]) == {"terminal_observation", "TimeLimit.truncated", "episode_metrics",
                                     "episode"}
            assert type(ep["r"]) is float and type(ep["l"]) is int
            assert ep["r"] == float(by_hand[i]) and ep["l"] == steps[i]
            # the same numbers as VecMonitor computes (it overwrites "episode" with its own)
            assert ep["r"] == twin_infos[i]["episode"]["r"] and ep["l"] == twin_infos[i]["episode"]["l"]
            assert ep["t"] >= last_t
            last_t = ep["t"]
            lengths.add(ep["l"])
            by_hand[i], steps[i] = 0.0, 0
        for k in np.flatnonzero(dones[::3]):  # each robot its own return (own effort term)
            distinct += len({infos[3 * k + i]["episode"]["r"] for i in range(3)}) == 3
    assert len(lengths) >= 3 and distinct > 0  # episodes really ended at different steps
    venv.step(np.zeros((venv.num_envs, 2), np.float32))
    venv.reset()  # a reset starts every slot's return afresh
    _, rewards, dones, _ = venv.step(np.zeros((venv.num_envs, 2), np.float32))
    np.testing.assert_array_equal(venv._returns, np.where(dones, 0.0, rewards))  # done: restarted


class _Capture(KVWriter):
    """Keeps every dump of an SB3 logger."""

    def __init__(self) -> None:
        self.dumps: list[dict] = []

    def write(self, key_values, key_excluded, step=0) -> None:
        self.dumps.append(dict(key_values))


class _Rewards(BaseCallback):
    """Sums each slot's rewards by hand, per episode."""

    def __init__(self, num_envs: int) -> None:
        super().__init__()
        self.running = np.zeros(num_envs)
        self.lengths = np.zeros(num_envs, int)
        self.episodes: list[tuple[float, int]] = []

    def _on_step(self) -> bool:
        self.running += self.locals["rewards"]
        self.lengths += 1
        for i in np.flatnonzero(self.locals["dones"]):
            self.episodes.append((self.running[i], self.lengths[i]))
            self.running[i], self.lengths[i] = 0.0, 0
        return True


def test_ppo_on_the_bare_vec_env_logs_episode_returns():
    venv = make_vec_env(2, scenario="train", action_layer="residual", max_cycles=20)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=128, n_epochs=1, seed=0, device="cpu")
    capture = _Capture()
    model.set_logger(Logger(None, [capture]))
    hand = _Rewards(venv.num_envs)
    model.learn(2 * 64 * venv.num_envs, callback=hand)
    # 128 steps per slot: at least 6 episodes of <= 20 steps each (failures end some early)
    assert len(hand.episodes) >= 6 * venv.num_envs
    buffer = list(model.ep_info_buffer)
    assert len(buffer) == len(hand.episodes)
    # the buffer is filled slot by slot in step order, like the callback's list
    for ep, (ret, length) in zip(buffer, hand.episodes, strict=True):
        assert ep["l"] == length <= 20
        assert ep["r"] == pytest.approx(ret, rel=1e-5)  # float32 sums vs float64 ones
    logged = [d["rollout/ep_rew_mean"] for d in capture.dumps if "rollout/ep_rew_mean" in d]
    assert len(logged) == 2
    assert logged[-1] == pytest.approx(np.mean([r for r, _ in hand.episodes]), rel=1e-5)


def test_monitor_semantics_evaluate_policy_and_a_vec_monitor_on_top():
    from stable_baselines3.common.monitor import Monitor

    venv = make_vec_env(1, max_cycles=5, action_layer="residual", eval_seed=7)
    assert venv.env_is_wrapped(Monitor) == [True] * 3 and venv.env_is_wrapped(VecMonitor) == [False] * 3
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=24, seed=0, device="cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "not wrapped with a Monitor" warning
        rewards, lengths = evaluate_policy(model, venv, n_eval_episodes=3, return_episode_rewards=True)
    assert lengths == [5, 5, 5] and all(np.isfinite(rewards))
    with pytest.warns(UserWarning, match="already wrapped with a `Monitor`"):
        wrapped = VecMonitor(make_vec_env(1, max_cycles=5, action_layer="residual", eval_seed=7))
    again, _ = evaluate_policy(model, wrapped, n_eval_episodes=3, return_episode_rewards=True)
    assert again == rewards  # VecMonitor's numbers are ours exactly: dropping it changes nothing


# ---------------------------------------------------------------- curriculum
class _Curriculum(BaseCallback):
    """Switches to test_payload at ``at`` steps, the way a curriculum callback would, and
    records each finished episode as (started after the switch, had a payload event)."""

    def __init__(self, how: str, at: int) -> None:
        super().__init__()
        self.how, self.at = how, at
        self.switched = False
        self.episodes: list[tuple[bool, bool]] = []

    def _payload(self) -> np.ndarray:
        return self.training_env.unwrapped.core.sim._ep.payload_at >= 0

    def _on_training_start(self) -> None:
        self.current = self._payload()  # per formation: the running episode's flag
        self.started_after = np.zeros(self.current.size, dtype=bool)

    def _on_step(self) -> bool:
        done = self.locals["dones"][::3]  # per formation (its 3 slots end together)
        payload = self._payload()  # finished formations: their new episode's already
        assert (payload[~done] == self.current[~done]).all()  # running episodes keep theirs
        for k in np.flatnonzero(done):
            self.episodes.append((bool(self.started_after[k]), bool(self.current[k])))
        self.current[done] = payload[done]
        self.started_after[done] = self.switched
        if not self.switched and self.num_timesteps >= self.at:
            env = self.training_env
            if self.how == "set_attr":
                env.set_attr("scenario", "test_payload")
            elif self.how == "env_method":
                env.env_method("set_scenario", "test_payload")
            else:
                env.set_options({"scenario": "test_payload"})
            self.switched = True
        return True


@pytest.mark.parametrize("how", ["set_attr", "env_method", "set_options"])
def test_curriculum_switch_reaches_the_auto_resets(how):
    venv = make_vec_env(3, scenario="paper", action_layer="residual", max_cycles=6)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=96, n_epochs=1, seed=0, device="cpu")
    # switch in the middle of the second episode: the one running then finishes as "paper"
    curriculum = _Curriculum(how, at=9 * venv.num_envs)
    model.learn(32 * venv.num_envs, callback=curriculum)
    assert venv.get_attr("scenario")[0].name == "test_payload"
    # per formation, episodes end at steps 6, 12, ..., 30; the switch comes at step 9, so
    # episodes 1 and 2 began before it (no payload), 3 to 5 after (payload events)
    assert curriculum.episodes == [(False, False)] * 6 + [(True, True)] * 9


def test_set_options_validates_at_once_and_keeps_next_reset_semantics():
    venv = make_vec_env(2, scenario="paper", max_cycles=4)
    with pytest.raises(ConfigError, match="unknown scenario 'nope'"):
        venv.set_options({"scenario": "nope"})
    with pytest.raises(ConfigError, match="one scenario for all slots"):
        venv.set_options([{"scenario": "paper"}] * 3 + [{"scenario": "test_payload"}] * 3)
    with pytest.raises(InputError, match="options must be a dict"):
        venv.set_options(3)
    assert venv.core.scenario.name == "paper"  # nothing changed
    with pytest.warns(UserWarning, match=r"ignoring unknown reset option\(s\) \['colour'\]"):
        venv.set_options({"colour": "red"})
    venv.set_options({"scenario": "test_payload"})  # SB3's pattern: set, then reset()
    venv.seed(0)
    venv.reset()
    assert (venv.core.sim._ep.payload_at >= 0).all()
    venv.set_options([{"scenario": "paper"}] * venv.num_envs)  # per-slot form, consistent
    venv.reset()
    assert (venv.core.sim._ep.payload_at < 0).all()


# ---------------------------------------------------------------- rl-zoo3
_ZOO_ONLY = {"n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "policy_kwargs"}


def _zoo_entry() -> dict:
    config = yaml.safe_load(ZOO_FILE.read_text())
    assert list(config) == ["formation_env/FormationResidual-v0"]
    return config["formation_env/FormationResidual-v0"]


def test_zoo_file_is_valid_ppo_and_matches_formation_env_train():
    from agents.train import ALGO_DEFAULTS, TrainConfig

    entry = _zoo_entry()
    assert "formation_env/FormationResidual-v0" in gym.registry
    ppo_args = set(inspect.signature(PPO.__init__).parameters) - {"self", "env", "policy"}
    assert set(entry) - _ZOO_ONLY <= ppo_args, set(entry) - _ZOO_ONLY - ppo_args
    # rl-zoo3 evals this string; a literal dict(...) call of known policy arguments
    call = ast.parse(entry["policy_kwargs"], mode="eval").body
    assert isinstance(call, ast.Call) and call.func.id == "dict" and not call.args
    policy_kwargs = {kw.arg: ast.literal_eval(kw.value) for kw in call.keywords}
    assert set(policy_kwargs) <= set(inspect.signature(ActorCriticPolicy.__init__).parameters)
    # formation-env train's settings, converted from 3 robot slots per formation step
    ppo, cfg = ALGO_DEFAULTS["ppo"], TrainConfig()
    expected = {k: v for k, v in ppo.items() if k not in ("batch_size", "policy_kwargs")}
    assert {k: entry[k] for k in expected} == expected
    assert policy_kwargs == ppo["policy_kwargs"]
    assert entry["batch_size"] * 3 == ppo["batch_size"]
    assert entry["n_envs"] == cfg.num_envs and entry["n_timesteps"] * 3 == cfg.timesteps
    assert entry["normalize"] is False and entry["policy"] == "MlpPolicy"
    assert entry["env_kwargs"] == {"reward": cfg.reward}
    env = gym.make("formation_env/FormationResidual-v0", **entry["env_kwargs"])  # accepted as they are
    assert env.unwrapped.core.reward_weights.velocity == cfg.reward["velocity"]
    assert entry["n_envs"] * entry["n_steps"] % entry["batch_size"] == 0  # whole minibatches


@pytest.mark.skipif(importlib.util.find_spec("rl_zoo3") is None,
                    reason="rl_zoo3 not installed (pip install -e '.[zoo]')")
def test_rl_zoo3_trains_with_the_file(tmp_path):
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo",
           "--env", "formation_env/FormationResidual-v0", "--gym-packages", "formation_env",
           "--conf-file", str(ZOO_FILE),
           "-n", "2000", "-f", "logs", "--seed", "0", "--eval-freq", "-1"]
    run = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "'batch_size', 512" in run.stdout  # our file's values were used
    (saved,) = tmp_path.glob("logs/ppo/formation_env-FormationResidual-v0_1/*.zip")
    model = PPO.load(saved, device="cpu")
    assert model.observation_space.shape == (93,) and model.action_space.shape == (6,)
    assert model.num_timesteps == 16 * 256  # one whole rollout of the file's n_envs x n_steps


# ---------------------------------------------------------------- video
@pytest.mark.skipif(importlib.util.find_spec("moviepy") is None,
                    reason="moviepy not installed (pip install -e '.[video]')")
def test_record_video_writes_an_mp4_of_one_episode(tmp_path):
    from gymnasium.wrappers import RecordVideo
    from moviepy.video.io.VideoFileClip import VideoFileClip

    env = gym.make("formation_env/Formation-v0", render_mode="rgb_array", max_cycles=8)
    env = RecordVideo(env, video_folder=str(tmp_path / "videos"))
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        done = term or trunc
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    assert video.name == "rl-video-episode-0.mp4"
    clip = VideoFileClip(str(video))
    try:
        assert tuple(clip.size) == (480, 480)
        assert clip.fps == 10 and clip.duration == pytest.approx(0.9, abs=0.11)  # reset + 8 frames
    finally:
        clip.close()


# ---------------------------------------------------------------- licence
def test_licence_file_matches_pyproject():
    tomllib = pytest.importorskip("tomllib", reason="tomllib needs Python >= 3.11")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License\n") and "Copyright (c) 2026 the formation-env authors" in text
    assert "THE SOFTWARE IS PROVIDED \"AS IS\"" in text
