"""Learned compensation: statistics and paired differences on known inputs, training smoke
run, shipped policies, evaluation determinism, the validation return against SB3's."""

import json

import numpy as np
import pytest

from agents.benchmark import LEARNED, markdown, summarise
from agents.evaluation import load_method, paired_differences, rollout
from agents.stats import mean_ci95, t_critical_975, worst_fraction_mean
from formation_env.envs.observation import obs_dim


def test_t_critical_values_match_tables():
    assert t_critical_975(1) == pytest.approx(12.706)
    assert t_critical_975(19) == pytest.approx(2.093)
    assert t_critical_975(40) == pytest.approx(2.021, abs=1e-3)
    assert t_critical_975(120) == pytest.approx(1.980, abs=1e-3)
    with pytest.raises(ValueError):
        t_critical_975(0)


def test_mean_ci95_and_worst_fraction_on_known_inputs():
    mean, ci = mean_ci95([1.0, 2.0, 3.0, 4.0, 5.0])
    assert mean == 3.0
    assert ci == pytest.approx(2.776 * np.sqrt(2.5) / np.sqrt(5))
    assert mean_ci95([7.0]) == (7.0, 0.0)
    same = 0.1 + 0.2  # 20 of them: numpy's mean is off by an ulp and the std is 5.7e-17
    assert mean_ci95(np.full(20, same)) == (same, 0.0)
    assert worst_fraction_mean(np.arange(1, 21)) == pytest.approx(19.5)  # worst 2 of 20
    assert worst_fraction_mean([3.0, 1.0]) == 3.0
    rng = np.random.default_rng(0)  # coverage of the interval: ~95 % of 2000 trials
    hits = 0
    for _ in range(2000):
        m, c = mean_ci95(rng.normal(10, 2, 20))
        hits += abs(m - 10) <= c
    assert 0.93 < hits / 2000 < 0.97


def test_summary_row_has_the_documented_json_shape():
    runs = {m: np.arange(4.0) for m in ("IAE_P", "IAE_S", "ITAE_P", "ITAE_S", "RMSE_P", "RMSE_S", "effort")}
    runs["failure"] = np.array([True, False, False, False])
    row = summarise("adaptive", "paper", runs)
    assert {"method", "scenario", "IAE_P", "IAE_S", "ITAE_P", "ITAE_S", "failure_rate"} <= set(row)
    assert set(row["IAE_P"]) == {"mean", "ci95"} and row["failure_rate"] == 0.25
    assert "| paper | adaptive |" in markdown([row])


def test_baseline_evaluation_is_deterministic_and_matches_the_reproduction():
    from baselines.reproduce import run_paper

    a = rollout(load_method("adaptive"), "test_theta", num_seeds=3)
    b = rollout(load_method("adaptive"), "test_theta", num_seeds=3)
    for key in ("IAE_P", "IAE_S", "effort"):
        np.testing.assert_array_equal(a[key], b[key])
    assert len(set(a["IAE_P"])) == 3  # theta differs per seed
    paper = rollout(load_method("adaptive"), "paper", num_seeds=2)
    assert paper["IAE_P"][0] == pytest.approx(run_paper()["adaptive"].metrics["IAE_P"], rel=1e-9)


def test_training_a_few_thousand_steps_saves_a_loadable_model(tmp_path):
    from agents.train import TrainConfig, train

    cfg = TrainConfig(timesteps=3072, num_envs=2, eval_every=1536, eval_episodes=1, checkpoints=1,
                      algo_kwargs={"n_steps": 256, "batch_size": 384})
    best = train(cfg, tmp_path, ["--timesteps", "3072"])
    meta = json.loads(best.with_suffix(".json").read_text())
    assert meta["command"].startswith("formation-env train") and meta["seed"] == 0
    assert {"torch", "stable_baselines3", "numpy"} <= set(meta["versions"])
    assert meta["config"]["noise_method"] == "ziggurat"  # the sidecar says which noise it trained on
    method = load_method(str(best))
    out = rollout(method, "paper", num_seeds=1)
    assert np.isfinite(out["IAE_P"]).all()


@pytest.mark.parametrize("name", sorted(LEARNED))
def test_shipped_policies_load_and_act(name):
    path = LEARNED[name]
    assert path.exists() and path.with_suffix(".json").exists(), f"{path} is not shipped"
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["command"].startswith("formation-env train")
    method = load_method(str(path), name)
    layer = "compensation" if "replace" in name else "residual"
    history = meta["config"].get("obs_history", 0)
    assert ("history" in name) == (history > 0)
    obs = np.zeros((6, obs_dim(layer, history)), np.float32)
    act = method.act(obs)
    assert act.shape == (6, 2) and np.isfinite(act).all()
    a = rollout(method, "test_noise", num_seeds=2)
    b = rollout(method, "test_noise", num_seeds=2)
    np.testing.assert_array_equal(a["IAE_P"], b["IAE_P"])


def test_paired_differences_on_known_per_seed_values():
    own = {"IAE_P": np.array([3.0, 5.0, 7.0]), "IAE_S": np.array([1.0, 1.0, 1.0])}
    ref = {"IAE_P": np.array([1.0, 2.0, 3.0]), "IAE_S": np.array([1.0, 2.0, 3.0])}
    d = paired_differences(own, ref)
    # per seed IAE_P: 2, 3, 4 (sd 1); IAE_S: 0, -1, -2 (sd 1): t_{0.975, 2} sd / sqrt(3)
    assert d["IAE_P"]["mean"] == pytest.approx(3.0) and d["IAE_S"]["mean"] == pytest.approx(-1.0)
    assert d["IAE_P"]["ci95"] == pytest.approx(4.303 / np.sqrt(3)) == d["IAE_S"]["ci95"]
    # the same shift on every seed: a zero-width interval, however spread the seeds are
    same_shift = paired_differences({"IAE_P": ref["IAE_P"] + 0.5}, ref, ("IAE_P",))["IAE_P"]
    assert same_shift["mean"] == pytest.approx(0.5) and same_shift["ci95"] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="same seeds"):
        paired_differences({"IAE_P": np.ones(2)}, {"IAE_P": np.ones(3)}, ("IAE_P",))


def test_benchmark_paired_differences_against_adaptive():
    from agents.benchmark import run_benchmark

    rows, _ = run_benchmark({"none": "none", "adaptive": "adaptive"}, ("test_theta",), num_seeds=3)
    by = {r["method"]: r for r in rows}
    assert by["adaptive"]["vs_adaptive"]["IAE_P"] == {"mean": 0.0, "ci95": 0.0}
    own = rollout(load_method("none"), "test_theta", num_seeds=3)
    ref = rollout(load_method("adaptive"), "test_theta", num_seeds=3)
    for m in ("IAE_P", "IAE_S"):  # own minus reference, seed by seed
        diff = own[m] - ref[m]
        assert len(set(diff)) == 3
        expected = mean_ci95(diff)
        got = by["none"]["vs_adaptive"][m]
        assert (got["mean"], got["ci95"]) == pytest.approx(expected)


def test_rollout_return_is_sb3s_mean_slot_return():
    from stable_baselines3.common.evaluation import evaluate_policy

    from agents.train import VALIDATION_SEED
    from formation_env.envs.sb3 import make_vec_env

    method = load_method(str(LEARNED["learned_residual"]))
    runs = rollout(method, "train", num_seeds=2, seed0=VALIDATION_SEED)
    env = make_vec_env(2, scenario="train", eval_seed=VALIDATION_SEED, **method.env_kwargs)
    returns, lengths = evaluate_policy(method.model, env, n_eval_episodes=6, deterministic=True,
                                       return_episode_rewards=True)
    assert np.mean(runs["return"]) == pytest.approx(np.mean(returns), rel=1e-5)
    assert sorted(runs["length"].tolist() * 3) == sorted(lengths)


def test_the_noise_method_is_an_evaluation_setting_for_every_method():
    """rollout / run_benchmark / --noise-method pick the sensor noise's generator: box-muller
    gives the rollout of an env made with it (the numbers before the default changed), the
    default is the ziggurat's, and an unknown name fails before any rollout."""
    from agents.benchmark import main_evaluate, run_benchmark
    from agents.runs import TrainConfig
    from formation_env.cli import UsageError
    from formation_env.errors import ConfigError

    adaptive = load_method("adaptive")
    bm = rollout(adaptive, "test_noise", num_seeds=2, noise_method="box-muller")
    default = rollout(adaptive, "test_noise", num_seeds=2)
    zig = rollout(adaptive, "test_noise", num_seeds=2, noise_method="ziggurat")
    np.testing.assert_array_equal(default["IAE_P"], zig["IAE_P"])
    assert (bm["IAE_P"] != zig["IAE_P"]).all()
    rows, _ = run_benchmark({"adaptive": "adaptive"}, ("test_noise",), 2, noise_method="box-muller",
                            record=())
    assert rows[0]["IAE_P"]["mean"] == pytest.approx(bm["IAE_P"].mean(), rel=1e-12)
    with pytest.raises(ConfigError, match="noise_method"):
        run_benchmark({"adaptive": "adaptive"}, ("test_noise",), 2, noise_method="polar")
    with pytest.raises(UsageError, match="--noise-method"):
        main_evaluate(["adaptive", "--noise-method", "polar"])
    with pytest.raises(ConfigError, match="noise_method"):
        TrainConfig(noise_method="polar").validated()
    assert TrainConfig().env_kwargs()["noise_method"] == "ziggurat"


def test_the_shipped_planning_agent_loads_acts_and_is_deterministic():
    from agents.benchmark import LEARNED_PLANNING
    from agents.obstacle_suite import obstacle_rollout
    from formation_env.envs.observation import DEFAULT_LIDAR_RAYS, DEFAULT_OBSTACLE_OBS

    path = LEARNED_PLANNING["learned_planning"]
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["command"].startswith("formation-env train --config agents/configs/ppo_planning.json")
    assert meta["config"]["layer"] == "planning" and meta["config"]["scenario"] == "train_obstacles"
    method = load_method(str(path), "learned_planning")
    dim = obs_dim("planning", 0, DEFAULT_OBSTACLE_OBS["planning"], DEFAULT_LIDAR_RAYS["planning"])
    assert method.act(np.zeros((6, dim), np.float32)).shape == (6, 2)
    a = obstacle_rollout(method, "gap", num_seeds=2)
    b = obstacle_rollout(method, "gap", num_seeds=2)
    np.testing.assert_array_equal(a["deviation_P"], b["deviation_P"])
