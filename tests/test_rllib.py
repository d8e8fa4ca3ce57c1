"""Ray RLlib: the env behind RLlib's multi-agent wrapper, ``train --backend rllib`` (PPO on
a local Ray with one remote env runner), its checkpoint and exported policy loaded by
``evaluate``. The RLlib tests need the ``ray`` extra (CI's ray step installs it); the
settings mapping and the flag checks run without it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.cli import main as cli
from agents.rllib_train import rllib_settings
from agents.train import ALGO_DEFAULTS, TrainConfig
from formation_env.envs.observation import obs_dim
from formation_env.errors import ConfigError

# ------------------------------------------------------------------ without Ray


def test_sb3_settings_map_onto_rllib() -> None:
    cfg = TrainConfig(num_envs=4, algo_kwargs={"learning_rate": 1e-3,
                                               "policy_kwargs": {"net_arch": [32, 16]}})
    training, model, log_std = rllib_settings(cfg)
    ppo = ALGO_DEFAULTS["ppo"]
    assert training["lr"] == 1e-3 and training["gamma"] == ppo["gamma"]
    assert training["lambda_"] == ppo["gae_lambda"] and training["clip_param"] == ppo["clip_range"]
    assert training["num_epochs"] == ppo["n_epochs"]
    assert training["train_batch_size_per_learner"] == ppo["n_steps"] * 4  # formation steps
    assert training["minibatch_size"] == min(ppo["batch_size"], ppo["n_steps"] * 4)
    assert model == {"fcnet_hiddens": [32, 16], "fcnet_activation": "tanh"}
    assert log_std is None  # the config's policy_kwargs replaced the default's log_std_init
    assert rllib_settings(TrainConfig())[2] == ALGO_DEFAULTS["ppo"]["policy_kwargs"]["log_std_init"]


@pytest.mark.parametrize("cfg, match", [
    (TrainConfig(algo="sac"), "ppo only"),
    (TrainConfig(algo_kwargs={"target_kl": 0.01}), "target_kl: no RLlib counterpart"),
    (TrainConfig(algo_kwargs={"policy_kwargs": {"ortho_init": False}}), "policy_kwargs.ortho_init"),
])
def test_settings_without_an_rllib_counterpart_are_errors(cfg: TrainConfig, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        rllib_settings(cfg)


def test_per_iteration_timers_are_backed_out_of_rllibs_moving_averages() -> None:
    from agents.rllib_train import per_iteration

    c, values, ema, prev = 0.01, [20.0, 10.0, 5.0], None, {}
    coeffs = {"training_iteration": c, "learner_update_timer": None}
    for x in values:  # RLlib's EMA: the first value as it is, then (1 - c) ema + c x
        ema = x if ema is None else (1 - c) * ema + c * x
        raw = {"training_iteration": ema, "learner_update_timer": 2 * x}
        got = per_iteration(raw, prev, coeffs)
        assert got["training_iteration"] == pytest.approx(x, rel=1e-9)
        assert got["learner_update_timer"] == 2 * x  # not an EMA: as it is
        prev = raw


@pytest.mark.parametrize("args, match", [
    (["--num-env-runners", "2"], "--num-env-runners: for --backend rllib only"),
    (["--address", "auto"], "--address: for --backend rllib only"),
    (["--backend", "rllib", "--progress"], "--progress: for --backend sb3 only"),
])
def test_rllib_flags_are_checked_before_anything_runs(args: list[str], match: str, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert cli(["train", *args, "--out", str(tmp_path / "run")]) == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_an_exported_policy_needs_its_sidecar(tmp_path: Path) -> None:
    from agents.evaluation import load_method
    from formation_env.cli import UsageError

    (tmp_path / "p.pt").write_bytes(b"not torchscript")
    with pytest.raises(UsageError, match="has no sidecar p.json"):
        load_method(str(tmp_path / "p.pt"))


# ------------------------------------------------------------------ with Ray

@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray")
    pytest.importorskip("ray.rllib")
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_the_env_passes_rllibs_multi_agent_check(ray_local) -> None:
    from ray.rllib.utils.pre_checks.env import check_multiagent_environments

    from formation_env.rllib import env_creator, policy_mapping_fn

    env = env_creator({"scenario": "test_noise", "action_layer": "residual"})
    check_multiagent_environments(env)
    obs, _ = env.reset(seed=3)
    assert sorted(obs) == ["robot_0", "robot_1", "robot_2"]
    assert {policy_mapping_fn(a) for a in obs} == {"shared"}
    # the wrapper adds nothing: the same numbers as the PettingZoo env itself
    import formation_env

    pz = formation_env.parallel_env(scenario="test_noise", action_layer="residual")
    ref, _ = pz.reset(seed=3)
    for agent in obs:
        np.testing.assert_array_equal(obs[agent], ref[agent])
    act = {a: np.full(2, 0.3, np.float32) for a in obs}
    o1, r1, *_ = env.step(act)
    o2, r2, *_ = pz.step(act)
    assert r1 == r2 and all(np.array_equal(o1[a], o2[a]) for a in o1)


@pytest.fixture(scope="module")
def rllib_run(ray_local, tmp_path_factory) -> Path:
    """Two PPO iterations (2 x 3072 robot-slot steps) with one remote env runner, on
    observations with a 2-step history (obs_history: env_config carries it)."""
    from agents.rllib_train import train_rllib

    out = tmp_path_factory.mktemp("rllib") / "run"
    cfg = TrainConfig(num_envs=4, timesteps=6000, eval_episodes=2, eval_every=3000, scenario="train",
                      obs_history=2)
    lines: list[str] = []
    export = train_rllib(cfg, out, ["--backend", "rllib"], num_env_runners=1, log=lines.append)
    assert export == out / "final_model.pt"
    assert lines[0].startswith("timesteps 6000 rounded up to 6144")
    return out


def test_rllib_training_writes_a_checkpoint_and_an_exported_policy(rllib_run: Path) -> None:
    out = rllib_run
    assert (out / "checkpoint" / "rllib_checkpoint.json").is_file()
    assert not any(p.name.startswith(".") for p in out.iterdir())  # no temporary left
    side = json.loads((out / "final_model.json").read_text())
    assert side["backend"] == "rllib" and side["config"]["layer"] == "residual"
    assert side["config"]["obs_history"] == 2
    assert side["timesteps_done"] == 6144 and side["rllib"]["iterations"] == 2
    assert side["rllib"]["num_env_runners"] == 1
    t = side["timers"]  # per-iteration values summed (not RLlib's EMAs): within the wall time
    assert 0 < t["sample_s"] and 0 < t["learn_s"] and t["sample_s"] + t["learn_s"] <= 1.01 * t["iteration_s"]
    assert [e["timesteps"] for e in side["evaluations"]] == [0, 3072, 6144]  # start, every 3000, end
    assert side["interrupted"] is False
    assert json.loads((out / "checkpoint.json").read_text())["model"]["kind"] == "checkpoint"


def test_evaluate_loads_the_checkpoint_and_the_export_alike(rllib_run: Path) -> None:
    from ray.rllib.core.rl_module.rl_module import RLModule

    from agents.evaluation import load_method, rollout

    exported = load_method(str(rllib_run / "final_model.pt"))
    checkpoint = load_method(str(rllib_run / "checkpoint"))
    assert exported.env_kwargs["action_layer"] == "residual"
    assert exported.env_kwargs == checkpoint.env_kwargs and exported.env_kwargs["obs_history"] == 2
    obs = np.random.default_rng(0).uniform(-2, 2, (7, obs_dim("residual", 2))).astype(np.float32)
    a1, a2 = exported.act(obs), checkpoint.act(obs)
    np.testing.assert_allclose(a1, a2, rtol=0, atol=1e-6)
    # independent truth: the RLModule's own deterministic action (the Gaussian's mean), clipped
    import torch

    module = RLModule.from_checkpoint(rllib_run / "checkpoint" / "learner_group" / "learner" / "rl_module"
                                      / "shared")
    with torch.no_grad():
        inputs = module.forward_inference({"obs": torch.as_tensor(obs)})["action_dist_inputs"].numpy()
    np.testing.assert_allclose(a1, np.clip(inputs[:, :2], -1, 1), rtol=0, atol=1e-6)
    # SB3's log_std_init -1 (the default PPO config) applied: after 2 small updates the log
    # std is still near it, for any observation (RLlib's own init: random biases near 0)
    np.testing.assert_allclose(inputs[:, 2:], -1.0, atol=0.05)
    assert a1.shape == (7, 2) and np.all(np.abs(a1) <= 1)
    # the final validation in the sidecar is this policy on the validation seeds
    runs = rollout(exported, "train", 2, 500_000)
    side = json.loads((rllib_run / "final_model.json").read_text())
    assert np.mean(runs["IAE_P"]) == pytest.approx(side["evaluations"][-1]["IAE_P"], rel=1e-6)


def test_evaluate_command_takes_the_exported_policy(rllib_run: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    assert cli(["evaluate", str(rllib_run / "final_model.pt"), "--scenario", "paper", "--seeds", "1"]) == 0
    assert "| paper | final_model |" in capsys.readouterr().out


def test_benchmark_takes_the_exported_policy(rllib_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    assert cli(["benchmark", "--policy", f"rl={rllib_run / 'final_model.pt'}", "--no-shipped", "--scenario",
                "paper", "--seeds", "1", "--no-figures", "--out", str(tmp_path), "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert {r["method"] for r in data["results"]} == {"none", "fixed", "adaptive", "rl"}
    assert data["methods"]["rl"]["kind"] == "exported torch policy"


def test_ctrl_c_saves_the_rllib_run_so_far(tmp_path: Path) -> None:
    """SIGINT mid-run: exit 130, the checkpoint and the export with sidecars saying so."""
    pytest.importorskip("ray.rllib")
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "agents.cli", "train", "--backend", "rllib", "--num-envs", "2",
           "--timesteps", "100000000", "--num-env-runners", "0", "--out", str(out)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        for line in proc.stdout:  # the untrained policy's validation: training has started
            if line.startswith("eval @ 0"):
                break
        time.sleep(2.0)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert "interrupted after" in err
    side = json.loads((out / "final_model.json").read_text())
    assert side["interrupted"] is True and (out / "final_model.pt").is_file()
    assert (out / "checkpoint" / "rllib_checkpoint.json").is_file()
    assert json.loads((out / "checkpoint.json").read_text())["interrupted"] is True
