"""formation-env sweep (agents/sweep.py): the config checks (no Ray needed), and one tiny
sweep run twice on a 2-CPU local Ray (shared by the tests below it)."""

from __future__ import annotations

import contextlib
import io
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from agents import cli
from agents.sweep import load_sweep, main
from formation_env.cli import UsageError

BASE = {"num_envs": 2, "timesteps": 384, "eval_every": 10**9, "eval_episodes": 2, "checkpoints": 0,
        "algo_kwargs": {"n_steps": 64, "batch_size": 128, "n_epochs": 1}}
TINY = {"base": BASE, "grid": {"algo_kwargs.learning_rate": [3e-4, 1e-3]}, "seeds": [0]}


def _strict(path: Path) -> Any:
    """The JSON in ``path``; NaN or Infinity in it fail the test."""
    def reject(name: str) -> None:
        raise AssertionError(f"{path}: {name} in strict JSON")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=reject)


def _write(path: Path, data: Any) -> Path:
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


@pytest.mark.parametrize(("config", "match"), [
    ({**TINY, "seed": 3}, r"unknown key\(s\) seed"),
    ({**TINY, "grid": {"learning_rate": [1e-3]}}, r"unknown grid key 'learning_rate'"),
    ({**TINY, "grid": {"timesteps.x": [1]}}, r"dotted key must be a path into"),
    ({**TINY, "grid": {"algo_kwargs.learning_rate": []}}, r"grid key algo_kwargs.learning_rate: needs a non"),
    ({**TINY, "grid": {"num_envs": [2, 0]}}, r"configuration 1 \(num_envs=0\): num_envs must be"),
    ({**TINY, "grid": {"reward.nonsense": [1.0]}}, r"configuration 0 \(reward.nonsense=1.0\): unknown"),
    ({**TINY, "grid": {"algo_kwargs.no_such_arg": [1]}}, r"PPO has no argument\(s\) no_such_arg"),
    ({**TINY, "grid": {"algo_kwargs": [{}], "algo_kwargs.gamma": [0.9]}}, r"overlap"),
    ({**TINY, "base": {"bogus": 1}}, r"base: unknown key\(s\) bogus"),
    ({**TINY, "base": {"seed": 1}}, r"base: seed"),
    ({**TINY, "seeds": []}, r"\"seeds\" must be a non-empty list"),
    ({**TINY, "seeds": [0, -1]}, r"\"seeds\" must be a non-empty list"),
    ({**TINY, "seeds": [1, 1]}, r"duplicates"),
    ({**TINY, "backend": "jax"}, r"\"backend\" must be one of sb3, rllib"),
    ({**TINY, "backend": "rllib", "base": {**BASE, "algo": "sac", "algo_kwargs": {}}}, r"ppo only"),
    ([1, 2], r"must hold a JSON object"),
])
def test_config_errors_are_usage_errors_and_write_nothing(tmp_path: Path, config: Any, match: str) -> None:
    path = _write(tmp_path / "bad.json", config)
    out = tmp_path / "out"
    with pytest.raises(UsageError, match=match):
        main([str(path), "--out", str(out)])
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json"]


def test_cli_reports_a_bad_config_in_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = _write(tmp_path / "bad.json", {**TINY, "grid": {"algo_kwargs.learning_rate": []}})
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("formation-env sweep: CONFIG ")
    assert not (tmp_path / "out").exists()


def test_used_out_needs_overwrite(tmp_path: Path) -> None:
    path = _write(tmp_path / "tiny.json", TINY)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "old.txt").write_text("x")
    with pytest.raises(UsageError, match="--overwrite"):
        main([str(path), "--out", str(tmp_path / "out")])
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["old.txt"]


def test_grid_is_the_cartesian_product_in_key_order(tmp_path: Path) -> None:
    grid = {"reward.velocity": [0.5, 1.0], "algo_kwargs.learning_rate": [1e-4, 3e-4, 1e-3]}
    sweep = load_sweep(_write(tmp_path / "g.json", {"base": BASE, "grid": grid}))
    assert sweep.seeds == (0, 1, 2)
    assert [tuple(o.values()) for o in sweep.overrides] == [
        (0.5, 1e-4), (0.5, 3e-4), (0.5, 1e-3), (1.0, 1e-4), (1.0, 3e-4), (1.0, 1e-3)]
    cfg = sweep.configs[4]
    assert cfg.reward == {"velocity": 1.0}
    assert cfg.algo_kwargs == {**BASE["algo_kwargs"], "learning_rate": 3e-4}
    assert len(sweep.trials()) == 18 and "seed" not in sweep.base
    assert load_sweep(_write(tmp_path / "none.json", {"base": BASE, "seeds": [4]})).trials() == [(0, 4)]


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, Path, str]]:
    """The tiny sweep run twice (into a/ and b/) on one 2-CPU local Ray."""
    ray = pytest.importorskip("ray")
    pytest.importorskip("ray.tune")
    root = tmp_path_factory.mktemp("sweep")
    path = _write(root / "tiny.json", TINY)
    started = not ray.is_initialized()
    if started:
        # "local": not a cluster that `ray start` may have left running on this machine
        ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            assert main([str(path), "--out", str(root / "a")]) == 0
        assert main([str(path), "--out", str(root / "b")]) == 0
        yield root / "a", root / "b", printed.getvalue()
    finally:
        if started:
            ray.shutdown()


def test_sweep_writes_table_and_a_loadable_best_policy(sweeps: tuple[Path, Path, str]) -> None:
    from agents.evaluation import load_method
    from formation_env.envs.sb3 import make_vec_env

    out, _, printed = sweeps
    record = _strict(out / "sweep.json")
    assert record["format"] == 1 and record["backend"] == "sb3" and record["seeds"] == [0]
    assert record["grid"] == TINY["grid"] and record["base"]["num_envs"] == 2
    configs = record["configurations"]
    assert [c["overrides"] for c in configs] == [{"algo_kwargs.learning_rate": v} for v in (3e-4, 1e-3)]
    for c in configs:
        (run,) = c["per_seed"]
        assert c["n"] == 1 and run["seed"] == 0 and c["IAE"] == {"mean": run["IAE"], "ci95": 0.0}
        assert run["IAE"] == pytest.approx(run["IAE_P"] + run["IAE_S"]) and run["IAE"] > 0
    best = record["best"]
    assert best["seed"] == 0 and best["IAE"] == min(c["IAE"]["mean"] for c in configs)
    policy = Path(best["policy"])
    assert policy == out / "best_model.zip" and policy.is_file() and (out / "best_model.json").is_file()
    sidecar = json.loads((out / "best_model.json").read_text(encoding="utf-8"))
    # the sidecar's command reruns the best run alone, from the config copied beside it
    assert sidecar["command"] == "formation-env train --config train_config.json"
    rerun = json.loads((out / "train_config.json").read_text(encoding="utf-8"))
    assert rerun == sidecar["config"] and rerun["seed"] == best["seed"]
    assert sidecar["config"]["algo_kwargs"]["learning_rate"] == configs[best["configuration"]]["overrides"][
        "algo_kwargs.learning_rate"]
    method = load_method(str(policy))
    assert method.model is not None and method.env_kwargs["action_layer"] == "residual"
    obs = make_vec_env(1, **method.env_kwargs).reset()  # evaluate's env for it; one step of the policy
    assert method.act(obs).shape == (3, 2)
    table = (out / "sweep.md").read_text(encoding="utf-8")
    rows = [line for line in table.splitlines() if line.startswith("| ")]
    assert len(rows) == 3 and "algo_kwargs.learning_rate" in rows[0] and "0.0003" in rows[1]
    assert rows[0] in printed and "best: configuration" in printed
    assert (out / "tune" / "sweep").is_dir()  # Tune's storage, default DIR/tune


def test_same_seeds_and_config_give_the_same_table(sweeps: tuple[Path, Path, str]) -> None:
    a, b, _ = sweeps
    first, second = (_strict(d / "sweep.json") for d in (a, b))
    assert first["configurations"] == second["configurations"]
    assert first["best"]["configuration"] == second["best"]["configuration"]


def test_a_failed_trial_fails_the_command_in_one_line(sweeps: tuple[Path, Path, str], tmp_path: Path,
                                                      capsys: pytest.CaptureFixture) -> None:
    # SB3 rejects batch_size 1 when it builds the model: the trial fails before training
    path = _write(tmp_path / "fails.json", {**TINY, "grid": {"algo_kwargs.batch_size": [1]}})
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "trial 0, configuration 0 (algo_kwargs.batch_size=1) seed 0, failed: ConfigError:" in err
    assert not (tmp_path / "out" / "sweep.json").exists()


def test_the_shipped_example_sweep_is_valid() -> None:
    from agents.sweep import load_sweep

    sweep = load_sweep(Path(__file__).resolve().parents[1] / "agents" / "configs" / "sweep_lr.json")
    assert len(sweep.trials()) == 9 and sweep.backend == "sb3"
