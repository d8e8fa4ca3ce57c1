"""The formation-env command: one-line errors with exit 2 before any computation or write,
exit 1 for failures during a run, --debug tracebacks, --version, atomic and strict outputs,
fresh training directories, validation at step 0 / periodically / on the final model, a
sidecar beside every model (all of them evaluable), the progress bar ending at the budget,
and Ctrl-C during training (exit 130 with a saved model)."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from agents.benchmark import LEARNED
from agents.cli import main
from formation_env.files import atomic_path, atomic_write_json, atomic_write_text, finite_or_none

TINY = {"eval_every": 1536, "eval_episodes": 1, "checkpoints": 1,
        "algo_kwargs": {"n_steps": 256, "batch_size": 384}}
TINY_ARGS = ["--timesteps", "3072", "--num-envs", "2"]
SHIPPED = LEARNED["learned_residual"]
ENTRY_POINT = Path(sys.executable).with_name("formation-env")


@dataclass
class Result:
    code: int
    out: str
    err: str


@pytest.fixture
def cli(capsys, tmp_path, monkeypatch):
    """Run formation-env in-process, in an empty working directory (tmp_path)."""
    monkeypatch.chdir(tmp_path)

    def run(*argv: str) -> Result:
        code = main(list(argv))
        out, err = capsys.readouterr()
        return Result(code, out, err)

    return run


def snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path below ``root`` with its content (None for directories)."""
    return {str(p.relative_to(root)): None if p.is_dir() else p.read_bytes() for p in sorted(root.rglob("*"))}


def no_temp_files(root: Path) -> bool:
    return not [p for p in root.rglob(".*.tmp*")]


def strict_load(path: Path) -> dict:
    """json.loads refusing NaN / Infinity (which json.dumps writes by default)."""

    def refuse(name: str) -> None:
        raise AssertionError(f"{path} holds non-standard JSON {name}")

    return json.loads(path.read_text(), parse_constant=refuse)


def assert_one_line_error(result: Result, command: str, *words: str, code: int = 2) -> None:
    assert result.code == code, result
    lines = result.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.err, result.err
    assert lines[0].startswith(f"formation-env {command}: "), lines[0]
    for word in words:
        assert word in lines[0], (word, lines[0])


@pytest.fixture
def nothing_runs(monkeypatch):
    """Make every computation fail loudly: a usage error must come before any of it."""

    def refuse(*args, **kwargs):
        raise AssertionError("computation started before the usage error")

    monkeypatch.setattr("formation_env.envs.sb3.make_vec_env", refuse)
    monkeypatch.setattr("agents.benchmark.rollout", refuse)
    monkeypatch.setattr("baselines.reproduce.run_paper", refuse)


# --- usage errors: exit 2, one line naming the problem, nothing computed or written --------

TRAIN_ARGUMENT_ERRORS = {
    "num_envs_0": (["--num-envs", "0"], "argument --num-envs: must be >= 1, got 0"),
    "num_envs_not_int": (["--num-envs", "x"], "argument --num-envs: must be an integer, got 'x'"),
    "seed_negative": (["--seed", "-1"], "argument --seed: must be >= 0, got -1"),
    "seed_too_large": (["--seed", str(2**32)], "argument --seed: must be < 4294967296"),
    "timesteps_0": (["--timesteps", "0"], "argument --timesteps: must be >= 1, got 0"),
    "timesteps_negative": (["--timesteps", "-5"], "argument --timesteps: must be >= 1, got -5"),
    "unknown_algo": (["--algo", "dqn"], "invalid choice: 'dqn'"),
    "unknown_option": (["--bogus"], "unrecognized arguments: --bogus"),
    "eval_every_0": (["--eval-every", "0"], "argument --eval-every: must be >= 1, got 0"),
    "eval_every_not_int": (["--eval-every", "1e5"], "argument --eval-every: must be an integer, got '1e5'"),
    "unknown_scenario": (["--scenario", "nope"], "argument --scenario: invalid choice: 'nope'"),
    "unknown_residual_base": (["--residual-base", "magic"], "argument --residual-base: invalid choice"),
    "residual_base_not_residual": (["--layer", "compensation", "--residual-base", "fixed"],
                                   "--residual-base: for --layer residual only, not compensation"),
    "residual_scale_0": (["--residual-scale", "0", "0.5"], "--residual-scale: must be a finite number > 0"),
    "residual_scale_nan": (["--residual-scale", "nan", "0.5"], "must be a finite number > 0, got nan"),
    "residual_scale_one_value": (["--residual-scale", "0.2"], "argument --residual-scale: expected 2"),
}


@pytest.mark.parametrize("argv, message", TRAIN_ARGUMENT_ERRORS.values(), ids=TRAIN_ARGUMENT_ERRORS)
def test_train_refuses_bad_arguments(cli, tmp_path, nothing_runs, argv, message):
    assert_one_line_error(cli("train", *argv), "train", message)
    assert snapshot(tmp_path) == {}


CONFIG_ERRORS = {
    "invalid_json": ('{"timesteps": 5', "invalid JSON"),
    "not_an_object": ("[1, 2]", "must hold a JSON object, got list"),
    "nan": ('{"timesteps": NaN}', "NaN is not JSON"),
    "duplicate_key": ('{"seed": 1, "seed": 2}', "duplicate key(s) ['seed']"),
    "unknown_key": ('{"tiemsteps": 5}', "unknown key(s) tiemsteps"),
    "timesteps_str": ('{"timesteps": "abc"}', "timesteps must be an int, got str 'abc'"),
    "timesteps_0": ('{"timesteps": 0}', "timesteps must be >= 1, got 0"),
    "timesteps_fraction": ('{"timesteps": 1.5}', "timesteps must be an int, got 1.5"),
    "num_envs_0": ('{"num_envs": 0}', "num_envs must be >= 1, got 0"),
    "seed_negative": ('{"seed": -1}', "seed must be >= 0, got -1"),
    "eval_every_0": ('{"eval_every": 0}', "eval_every must be >= 1, got 0"),
    "eval_episodes_0": ('{"eval_episodes": 0}', "eval_episodes must be >= 1, got 0"),
    "checkpoints_negative": ('{"checkpoints": -1}', "checkpoints must be >= 0, got -1"),
    "torch_threads_0": ('{"torch_threads": 0}', "torch_threads must be >= 1, got 0"),
    "layer": ('{"layer": "velocity"}', "unknown layer 'velocity'"),
    "scenario": ('{"scenario": "nope"}', "unknown scenario 'nope'"),
    "residual_base": ('{"residual_base": "magic"}', "unknown residual_base 'magic'"),
    "residual_scale_length": ('{"residual_scale": [0.2]}', "residual_scale must be 2 numbers"),
    "residual_scale_negative": ('{"residual_scale": [0.2, -1]}', "residual_scale[1] must be > 0"),
    "reward_not_object": ('{"reward": 3}', "reward must be an object of RewardWeights fields"),
    "reward_unknown_key": ('{"reward": {"speed": 1}}', "unknown reward key(s) speed"),
    "reward_str": ('{"reward": {"velocity": "high"}}', "reward.velocity must be a number"),
    "reward_negative": ('{"reward": {"pose": -1}}', "reward.pose must be >= 0"),
    "algo_kwargs_list": ('{"algo_kwargs": []}', "algo_kwargs must be an object of PPO arguments"),
    "algo_kwargs_unknown": ('{"algo_kwargs": {"n_stepz": 8}}', "PPO has no argument(s) n_stepz"),
    "algo_kwargs_sac_only": ('{"algo_kwargs": {"buffer_size": 8}}', "PPO has no argument(s) buffer_size"),
    "algo_kwargs_reserved": ('{"algo_kwargs": {"seed": 1}}', "seed set by formation-env train"),
    "policy_kwargs_unknown": ('{"algo_kwargs": {"policy_kwargs": {"net_arc": [8]}}}',
                              "ActorCriticPolicy has no argument(s) net_arc"),
}


@pytest.mark.parametrize("text, message", CONFIG_ERRORS.values(), ids=CONFIG_ERRORS)
def test_train_refuses_bad_config_before_building_anything(cli, tmp_path, nothing_runs, text, message):
    (tmp_path / "c.json").write_text(text)
    before = snapshot(tmp_path)
    assert_one_line_error(cli("train", "--config", "c.json"), "train", "--config c.json: ", message)
    assert snapshot(tmp_path) == before


def test_train_refuses_a_missing_or_directory_config(cli, tmp_path, nothing_runs):
    assert_one_line_error(cli("train", "--config", "nope.json"), "train", "--config nope.json: no such file")
    (tmp_path / "d").mkdir()
    assert_one_line_error(cli("train", "--config", "d"), "train", "--config d: is a directory")
    assert snapshot(tmp_path) == {"d": None}


def test_train_refuses_algo_kwargs_values_sb3_rejects(cli, tmp_path):
    (tmp_path / "c.json").write_text('{"algo_kwargs": {"batch_size": "x"}}')
    assert_one_line_error(cli("train", "--config", "c.json", *TINY_ARGS), "train",
                          "algo_kwargs rejected by PPO: TypeError")
    assert snapshot(tmp_path) == {"c.json": b'{"algo_kwargs": {"batch_size": "x"}}'}


def test_train_refuses_unwritable_or_used_output_directories(cli, tmp_path, nothing_runs):
    (tmp_path / "f.txt").write_text("x")
    assert_one_line_error(cli("train", "--out", "f.txt"), "train", "--out f.txt", "is not a directory")
    assert_one_line_error(cli("train", "--out", "f.txt/run"), "train", "--out f.txt/run",
                          "f.txt is not a directory")
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "best_model.zip").write_text("an earlier run")
    assert_one_line_error(cli("train", "--out", "used"), "train", "--out used is not empty", "--overwrite")
    # --overwrite never empties the working directory (or a parent of it)
    assert_one_line_error(cli("train", "--out", ".", "--overwrite"), "train", "--overwrite would empty .")
    assert snapshot(tmp_path) == {"f.txt": b"x", "used": None, "used/best_model.zip": b"an earlier run"}


EVALUATE_ERRORS = {
    "seeds_0": (["adaptive", "--seeds", "0"], ["argument --seeds: must be >= 1, got 0"]),
    "seed0_negative": (["adaptive", "--seed0", "-1"], ["argument --seed0: must be >= 0, got -1"]),
    "unknown_scenario": (["adaptive", "--scenario", "nope"], ["argument --scenario: invalid choice: 'nope'"]),
    "missing_policy": (["nope.zip"], ["no policy 'nope.zip'"]),
    "json_under_a_file": (["adaptive", "--json", "f.txt/r.json"],
                          ["--json f.txt/r.json", "f.txt is not a directory"]),
    "json_is_a_directory": (["adaptive", "--json", "d"], ["--json d", "d is a directory"]),
    "out_is_a_file": (["adaptive", "--out", "f.txt"], ["--out f.txt", "is not a directory"]),
    "unknown_algo": (["adaptive", "--algo", "dqn"], ["argument --algo: invalid choice: 'dqn'"]),
    "unknown_layer": (["adaptive", "--layer", "magic"], ["argument --layer: invalid choice: 'magic'"]),
    "unknown_residual_base": (["adaptive", "--residual-base", "x"], ["argument --residual-base: invalid"]),
    "residual_scale_negative": (["adaptive", "--residual-scale", "-1", "1"],
                                ["argument --residual-scale: must be a finite number > 0, got -1"]),
    "policy_flags_on_a_baseline": (["adaptive", "--layer", "residual", "--algo", "ppo"],
                                   ["--algo, --layer: for a policy zip; adaptive is a baseline"]),
    "plot_is_a_switch": (["adaptive", "--plot", "yes"], ["unrecognized arguments: yes"]),
}


@pytest.mark.parametrize("argv, words", EVALUATE_ERRORS.values(), ids=EVALUATE_ERRORS)
def test_evaluate_refuses_bad_arguments(cli, tmp_path, nothing_runs, argv, words):
    (tmp_path / "f.txt").write_text("x")
    (tmp_path / "d").mkdir()
    assert_one_line_error(cli("evaluate", *argv), "evaluate", *words)
    assert snapshot(tmp_path) == {"d": None, "f.txt": b"x"}


def _sidecar(**config) -> str:
    meta = json.loads(SHIPPED.with_suffix(".json").read_text())
    meta["config"].update(config)
    return json.dumps(meta)


POLICY_ERRORS = {
    "corrupt_zip": (b"not a zip", None, "cannot load policy p.zip as ppo: not a Stable-Baselines3 model zip"),
    "sidecar_format_newer": (SHIPPED.read_bytes(), json.dumps({"format": 99, "config": {}}),
                             "sidecar p.json: format 99 is newer than this formation-env reads (up to 2)"),
    "sidecar_format_not_int": (SHIPPED.read_bytes(), json.dumps({"format": "2", "config": {}}),
                               "sidecar p.json: \"format\" must be an integer >= 1, got '2'"),
    "truncated_zip": (SHIPPED.read_bytes()[:20000], None, "cannot load policy p.zip"),
    "no_sidecar": (SHIPPED.read_bytes(), "", "p.zip has no sidecar p.json"),
    "sidecar_invalid_json": (SHIPPED.read_bytes(), '{"config": ', "sidecar p.json: invalid JSON"),
    "sidecar_not_object": (SHIPPED.read_bytes(), "[]", "sidecar p.json: must hold a JSON object"),
    "sidecar_without_config": (SHIPPED.read_bytes(), "{}", 'sidecar p.json: no "config" object'),
    "sidecar_unknown_algo": (SHIPPED.read_bytes(), _sidecar(algo="dqn"), "unknown algo 'dqn'; known: ppo"),
    "sidecar_unknown_layer": (SHIPPED.read_bytes(), _sidecar(layer="magic"), "unknown layer 'magic'"),
    "sidecar_bad_residual_scale": (SHIPPED.read_bytes(), _sidecar(residual_scale=3), "residual_scale"),
    "sidecar_wrong_layer": (SHIPPED.read_bytes(), _sidecar(layer="compensation"),
                            "observation_space has shape (31,), but the compensation layer"),
}


@pytest.mark.parametrize("zip_bytes, sidecar, message", POLICY_ERRORS.values(), ids=POLICY_ERRORS)
def test_evaluate_refuses_corrupt_or_inconsistent_policies(cli, tmp_path, nothing_runs, zip_bytes, sidecar,
                                                           message):
    (tmp_path / "p.zip").write_bytes(zip_bytes)
    if sidecar != "":
        (tmp_path / "p.json").write_text(_sidecar() if sidecar is None else sidecar)
    before = snapshot(tmp_path)
    assert_one_line_error(cli("evaluate", "p.zip", "--json", "r.json"), "evaluate", message)
    assert snapshot(tmp_path) == before


def test_benchmark_checks_every_policy_and_output_before_the_first_rollout(cli, tmp_path, monkeypatch,
                                                                           nothing_runs):
    (tmp_path / "f.txt").write_text("x")
    assert_one_line_error(cli("benchmark", "--seeds", "0"), "benchmark", "argument --seeds: must be >= 1")
    assert_one_line_error(cli("benchmark", "--out", "f.txt/b"), "benchmark", "--out f.txt/b")
    assert_one_line_error(cli("benchmark", "--json", "f.txt/b.json"), "benchmark", "--json f.txt/b.json")
    (tmp_path / "bad.zip").write_bytes(b"not a zip")
    (tmp_path / "bad.json").write_text(_sidecar())
    monkeypatch.setitem(LEARNED, "learned_residual", tmp_path / "bad.zip")
    assert_one_line_error(cli("benchmark", "--quick"), "benchmark", "cannot load policy", "bad.zip")
    assert sorted(snapshot(tmp_path)) == ["bad.json", "bad.zip", "f.txt"]


BENCHMARK_ERRORS = {
    "policy_without_name": (["--policy", "p.zip"], "--policy 'p.zip': give NAME=PATH, e.g. mine=model.zip"),
    "policy_without_path": (["--policy", "mine="], "--policy 'mine=': give NAME=PATH"),
    "policy_empty_name": (["--policy", "=p.zip"], "--policy '=p.zip': NAME must be letters, digits"),
    "policy_name_with_a_pipe": (["--policy", "a|b=p.zip"], "NAME must be letters, digits"),
    "policy_name_a_baseline": (["--policy", "adaptive=p.zip"], "adaptive is a built-in method"),
    "policy_name_a_shipped_one": (["--policy", "learned_residual=p.zip", "--no-shipped"],
                                  "learned_residual is a built-in method"),
    "policy_name_twice": (["--policy", "m=p.zip", "--policy", "m=p.zip"], "--policy m given twice"),
    "policy_missing_file": (["--policy", "m=nope.zip"], "--policy 'm=nope.zip': no such file nope.zip"),
    "policy_a_baseline_as_path": (["--policy", "m=adaptive"], "no such file adaptive"),
    "flags_without_policy": (["--layer", "residual"], "--layer: describe --policy zips, and no --policy"),
    "scenario_outside_the_suite": (["--scenario", "train"], "argument --scenario: invalid choice: 'train'"),
    "unknown_algo": (["--policy", "m=p.zip", "--algo", "dqn"], "argument --algo: invalid choice: 'dqn'"),
    "json_onto_a_sidecar": (["--policy", "m=p.zip", "--json", "p.json"], "--json p.json: that is p.zip or"),
    "flags_contradict_a_sidecar": (["--policy", "m=p.zip", "--layer", "compensation"],
                                   "--layer compensation contradicts sidecar p.json"),
    "seeds_0": (["--seeds", "0"], "argument --seeds: must be >= 1, got 0"),
}


@pytest.mark.parametrize("argv, message", BENCHMARK_ERRORS.values(), ids=BENCHMARK_ERRORS)
def test_benchmark_refuses_bad_policies_and_flags_before_the_first_rollout(cli, tmp_path, nothing_runs, argv,
                                                                          message):
    (tmp_path / "p.zip").write_bytes(SHIPPED.read_bytes())
    (tmp_path / "p.json").write_text(_sidecar())
    before = snapshot(tmp_path)
    assert_one_line_error(cli("benchmark", *argv), "benchmark", message)
    assert snapshot(tmp_path) == before


def test_reproduce_checks_its_outputs_before_simulating(cli, tmp_path, nothing_runs):
    (tmp_path / "f.txt").write_text("x")
    assert_one_line_error(cli("reproduce", "--out", "f.txt"), "reproduce", "--out f.txt", "not a directory")
    assert_one_line_error(cli("reproduce", "--json", "f.txt/t.json"), "reproduce", "--json f.txt/t.json")
    assert snapshot(tmp_path) == {"f.txt": b"x"}


def test_version_prints_the_package_version(cli):
    import formation_env

    result = cli("--version")
    assert (result.code, result.out, result.err) == (0, f"formation-env {formation_env.__version__}\n", "")
    assert "--version" in cli("--help").out


def test_warmup_compiles_everything_and_says_where_the_cache_is(cli):
    from formation_env import _jit

    result = cli("warmup")
    assert result.code == 0 and result.err == ""
    assert result.out.startswith("kernels ready in ") and str(_jit.cache_dir()) in result.out
    assert_one_line_error(cli("warmup", "--fast"), "warmup", "unrecognized arguments: --fast")


def test_a_reader_that_leaves_early_is_not_an_error():
    """`formation-env --help | head -1` once head has gone: exit 141 (SIGPIPE), no traceback."""
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the first write: every write fails with EPIPE
    try:
        proc = subprocess.run([str(_entry_point()), "--help"], stdout=write, stderr=subprocess.PIPE,
                              text=True, timeout=60)
    finally:
        os.close(write)
    assert proc.returncode == 141 and proc.stderr == "", proc.stderr


def test_unknown_or_missing_command_is_a_one_line_usage_error(cli):
    for argv in (["nope"], [], ["--debug"], ["--bogus", "train"]):
        result = cli(*argv)
        assert result.code == 2 and len(result.err.strip().splitlines()) == 1, (argv, result)
        assert result.err.startswith("formation-env: ")


# --- failures during a run, --debug, Ctrl-C, --help -----------------------------------------

def test_a_failure_during_the_run_exits_1_with_one_line_and_a_hint(cli, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("boom\nsecond line")

    monkeypatch.setattr("baselines.reproduce.run_paper", boom)
    result = cli("reproduce", "--no-figures")
    assert_one_line_error(result, "reproduce", "error: RuntimeError: boom second line", "--debug", code=1)


@pytest.mark.parametrize("where", ["global", "subcommand"])
def test_debug_prints_the_traceback(cli, monkeypatch, where):
    def boom(*args, **kwargs):
        raise RuntimeError("boom")

    def debug(command: str, *rest: str) -> Result:
        return cli("--debug", command, *rest) if where == "global" else cli(command, *rest, "--debug")

    monkeypatch.setattr("baselines.reproduce.run_paper", boom)
    result = debug("reproduce", "--no-figures")
    assert result.code == 1 and "Traceback" in result.err and "in boom" in result.err
    assert result.err.strip().splitlines()[-1] == "formation-env reproduce: error: RuntimeError: boom"
    result = debug("train", "--num-envs", "0")
    assert result.code == 2 and "Traceback" in result.err and "UsageError" in result.err
    assert result.err.strip().splitlines()[-1].startswith("formation-env train: argument --num-envs")


def test_ctrl_c_outside_training_exits_130(cli, monkeypatch):
    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("baselines.reproduce.run_paper", interrupt)
    assert_one_line_error(cli("reproduce"), "reproduce", "interrupted", code=130)


@pytest.mark.parametrize("command", ["reproduce", "train", "evaluate", "benchmark"])
def test_help_of_every_subcommand_shows_defaults(cli, command):
    result = cli(command, "--help")
    assert result.code == 0 and result.err == ""
    assert f"usage: formation-env {command}" in result.out and "--debug" in result.out
    assert "(default: " in result.out
    top = cli("--help")
    assert top.code == 0 and "--debug" in top.out and "COMMAND" in top.out


# --- atomic, strict outputs --------------------------------------------------------------

@pytest.mark.parametrize("stop", [RuntimeError, KeyboardInterrupt])
def test_atomic_path_keeps_the_old_file_when_the_writer_fails(tmp_path, stop):
    target = tmp_path / "fig.png"
    target.write_text("old")
    with pytest.raises(stop), atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".fig.tmp") and tmp.suffix == ".png"
        tmp.write_text("half a fig")
        raise stop
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png"]


def test_atomic_writes_follow_symlinks_and_never_replace_devices_or_pipes(cli, tmp_path):
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    atomic_write_text(link, "new")
    assert link.is_symlink() and target.read_text() == "new"
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    with pytest.raises(OSError, match="not a regular file"):
        atomic_write_text(fifo, "x")
    assert stat.S_ISFIFO(fifo.lstat().st_mode)
    assert_one_line_error(cli("reproduce", "--no-figures", "--json", str(fifo)), "reproduce",
                          "not a regular file")
    assert stat.S_ISFIFO(fifo.lstat().st_mode)
    assert_one_line_error(cli("evaluate", "adaptive", "--seeds", str(10**9)), "evaluate", "--seeds",
                          "< 1000001")


def test_atomic_writes_replace_whole_files_with_ordinary_permissions(tmp_path):
    target = tmp_path / "t.csv"
    atomic_write_text(target, "a,b\r\n1,2\r\n")
    assert target.read_bytes() == b"a,b\r\n1,2\r\n"  # newlines as given
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask  # not a temp file's 0o600
    atomic_write_json(target, {"x": np.float32(1.5), "y": np.arange(2)})
    assert json.loads(target.read_text()) == {"x": 1.5, "y": [0, 1]}
    with pytest.raises(ValueError):
        atomic_write_json(target, {"x": float("nan")})
    assert json.loads(target.read_text()) == {"x": 1.5, "y": [0, 1]}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]
    assert finite_or_none(float("-inf")) is None and finite_or_none(None) is None and finite_or_none(2) == 2.0


def test_a_failing_figure_writer_leaves_the_old_figure(cli, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    old = tmp_path / "figs" / "fig3a_trajectory_none.png"
    old.parent.mkdir()
    old.write_bytes(b"old figure")

    def half_then_fail(self, fname, **kwargs):
        Path(fname).write_bytes(b"\x89PNG half")
        raise OSError("disk full")

    monkeypatch.setattr(Figure, "savefig", half_then_fail)
    assert_one_line_error(cli("reproduce", "--out", "figs", "--json", "t.json"), "reproduce",
                          "error: OSError: disk full", code=1)
    assert old.read_bytes() == b"old figure"
    assert sorted(p.name for p in old.parent.iterdir()) == [old.name] and not (tmp_path / "t.json").exists()


def test_evaluate_writes_strict_json_and_tables(cli, tmp_path):
    result = cli("evaluate", "adaptive", "--scenario", "paper", "--seeds", "1", "--out", "ev",
                 "--json", "ev/r.json")
    assert result.code == 0, result.err
    rows = strict_load(tmp_path / "ev" / "r.json")["results"]
    assert [(r["method"], r["scenario"]) for r in rows] == [("adaptive", "paper")]
    assert sorted(p.name for p in (tmp_path / "ev").iterdir()) == ["benchmark.csv", "benchmark.md", "r.json"]


# --- training: fresh directories, strict sidecars, Ctrl-C ----------------------------------

@pytest.fixture
def tiny_config(tmp_path):
    def write(**changes) -> str:
        (tmp_path / "tiny.json").write_text(json.dumps({**TINY, **changes}))
        return "tiny.json"

    return write


def test_train_refuses_a_used_directory_and_overwrite_empties_it(cli, tmp_path, tiny_config):
    from agents.evaluation import load_method

    result = cli("train", "--config", tiny_config(), *TINY_ARGS, "--out", "run")
    assert result.code == 0, result.err
    run = tmp_path / "run"
    for name in ("best_model", "final_model"):
        meta = strict_load(run / f"{name}.json")
        assert meta["interrupted"] is False and meta["timesteps_done"] == 3072
        assert isinstance(meta["best_mean_reward"], float)
        assert meta["best_model_source"].startswith("evaluation at ")
    assert (run / "checkpoints" / "ppo_residual_3072_steps.zip").exists() and no_temp_files(run)
    before = snapshot(tmp_path)
    assert_one_line_error(cli("train", "--config", "tiny.json", *TINY_ARGS, "--out", "run"), "train",
                          "--out run is not empty")
    assert snapshot(tmp_path) == before
    (run / "stale.txt").write_text("from somewhere else")
    result = cli("train", "--config", "tiny.json", "--timesteps", "1536", "--num-envs", "2", "--out", "run",
                 "--overwrite")
    assert result.code == 0, result.err
    assert not (run / "stale.txt").exists()
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == [
        "ppo_residual_1536_steps.json", "ppo_residual_1536_steps.zip"]
    assert [p.name for p in (run / "tb").iterdir()] == ["ppo_residual_1"]  # one run's logs
    assert strict_load(run / "best_model.json")["timesteps_done"] == 1536
    load_method(str(run / "final_model.zip"))


def _validation_of(path: Path) -> dict:
    """IAE_P and IAE_S of the model at ``path`` on train's validation episodes (1 formation)."""
    from agents.evaluation import load_method, rollout
    from agents.train import VALIDATION_SEED

    runs = rollout(load_method(str(path)), "train", num_seeds=1, seed0=VALIDATION_SEED)
    return {m: float(runs[m][0]) for m in ("IAE_P", "IAE_S")}


def test_every_model_of_a_run_has_a_sidecar_and_can_be_evaluated(cli, tmp_path, tiny_config, monkeypatch):
    from stable_baselines3.common.callbacks import ProgressBarCallback

    bar: dict = {}
    close = ProgressBarCallback._on_training_end

    def record_bar(self):
        bar.update(n=self.pbar.n, total=self.pbar.total)
        close(self)

    monkeypatch.setattr(ProgressBarCallback, "_on_training_end", record_bar)
    result = cli("train", "--config", tiny_config(checkpoints=2), "--timesteps", "3000", "--num-envs", "2",
                 "--eval-every", "1536", "--out", "run", "--progress")
    assert result.code == 0, result.err
    # 3000 is not a whole number of PPO rounds (256 steps x 6 slots): SB3 would run to 3072 and
    # its bar, counting to 3000, would end past 100 %; the budget is rounded up instead
    assert "timesteps 3000 rounded up to 3072" in result.out
    assert bar == {"n": 3072, "total": 3072}
    lines = [line for line in result.out.splitlines() if line.startswith("eval @ ")]
    assert [line.split(":")[0] for line in lines] == ["eval @ 0", "eval @ 1536", "eval @ 3072"]
    assert all("mean return -" in line and "; IAE_P+IAE_S " in line for line in lines)
    run = tmp_path / "run"
    models = {"best": run / "best_model.zip", "final": run / "final_model.zip",
              "checkpoint_1536": run / "checkpoints" / "ppo_residual_1536_steps.zip",
              "checkpoint_3072": run / "checkpoints" / "ppo_residual_3072_steps.zip"}
    metas = {name: strict_load(path.with_suffix(".json")) for name, path in models.items()}
    evaluations = metas["final"]["evaluations"]
    assert [e["timesteps"] for e in evaluations] == [0, 1536, 3072]
    assert all(set(e) == {"timesteps", "mean_reward", "IAE_P", "IAE_S", "failure_rate"} for e in evaluations)
    for name, meta in metas.items():
        kind, _, steps = name.partition("_")
        assert meta["format"] == 2 and meta["model"]["kind"] == kind
        assert meta["config"]["eval_every"] == 1536 and meta["command"].endswith("--progress")
        if steps:  # a checkpoint: its own timesteps, the validations up to it
            assert meta["model"]["timesteps"] == int(steps)
            assert meta["evaluations"] == [e for e in evaluations if e["timesteps"] <= int(steps)]
    assert metas["final"]["model"]["timesteps"] == 3072 and metas["best"]["evaluations"] == evaluations
    best = max(evaluations, key=lambda e: e["mean_reward"])
    assert metas["best"]["model"]["timesteps"] == best["timesteps"]
    assert metas["final"]["best_model_source"] == f"evaluation at {best['timesteps']} timesteps"
    # the last validation is the final model's (after SB3's last update), the first the untrained one's
    final = _validation_of(models["final"])
    assert final == {m: evaluations[-1][m] for m in ("IAE_P", "IAE_S")}
    assert _validation_of(models["checkpoint_3072"]) == final
    for name, path in models.items():
        result = cli("evaluate", str(path), "--scenario", "paper", "--seeds", "1", "--out", f"ev_{name}",
                     "--json", f"ev_{name}/r.json")
        assert result.code == 0, (name, result.err)
        data = strict_load(tmp_path / f"ev_{name}" / "r.json")
        assert [r["method"] for r in data["results"]] == [path.stem]
        assert data["methods"][path.stem]["settings_from"] == f"sidecar {path.with_suffix('.json')}"


def test_a_run_shorter_than_eval_every_is_validated_at_step_0_and_on_the_final_model(cli, tmp_path,
                                                                                     tiny_config):
    config = tiny_config(eval_every=10**9, checkpoints=0)
    result = cli("train", "--config", config, *TINY_ARGS, "--out", "run")
    assert result.code == 0, result.err
    assert [line.split(":")[0] for line in result.out.splitlines() if line.startswith("eval @")] == [
        "eval @ 0", "eval @ 3072"]
    meta = strict_load(tmp_path / "run" / "final_model.json")
    assert [e["timesteps"] for e in meta["evaluations"]] == [0, 3072]
    assert _validation_of(tmp_path / "run" / "final_model.zip") == {
        m: meta["evaluations"][-1][m] for m in ("IAE_P", "IAE_S")}
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == [
        "best_model.json", "best_model.zip", "evaluations.npz", "final_model.json", "final_model.zip", "tb"]
    npz = np.load(tmp_path / "run" / "evaluations.npz")
    assert npz["timesteps"].tolist() == [0, 3072] and npz["results"].shape == npz["IAE_P"].shape == (2, 1)


def test_without_a_finite_validation_return_the_best_model_is_the_final_one(cli, tmp_path, tiny_config,
                                                                            monkeypatch):
    import agents.evaluation

    rollout = agents.evaluation.rollout

    def nan_returns(*args, **kwargs):
        runs = rollout(*args, **kwargs)
        return {**runs, "return": np.full_like(runs["return"], np.nan)}

    monkeypatch.setattr(agents.evaluation, "rollout", nan_returns)
    config = tiny_config(eval_every=10**9, checkpoints=0)
    result = cli("train", "--config", config, *TINY_ARGS, "--out", "run")
    assert result.code == 0, result.err
    text = (tmp_path / "run" / "best_model.json").read_text()
    assert "Infinity" not in text and "NaN" not in text
    meta = strict_load(tmp_path / "run" / "best_model.json")
    assert meta["best_mean_reward"] is None
    assert [e["mean_reward"] for e in meta["evaluations"]] == [None, None]
    assert meta["best_model_source"] == "final (no finite evaluation return)"
    assert meta["model"] == {"kind": "best", "timesteps": 3072}


def test_ctrl_c_during_training_saves_the_final_model_and_exits_130(cli, tmp_path, tiny_config, monkeypatch):
    from agents.evaluation import load_method
    from formation_env.envs.sb3 import FormationVecEnv

    step_wait, calls = FormationVecEnv.step_wait, [0]

    def interrupted_step_wait(self):
        calls[0] += 1  # the 600-step validation at 0, 256 training steps, Ctrl-C in the one at 1536
        if calls[0] > 1000:
            raise KeyboardInterrupt
        return step_wait(self)

    monkeypatch.setattr(FormationVecEnv, "step_wait", interrupted_step_wait)
    result = cli("train", "--config", tiny_config(), "--timesteps", "1000000", "--num-envs", "2",
                 "--out", "run")
    assert_one_line_error(result, "train", "interrupted after", "of 1000000 timesteps", "run/final_model.zip",
                          code=130)
    run = tmp_path / "run"
    meta = strict_load(run / "final_model.json")
    assert meta["interrupted"] is True and 0 < meta["timesteps_done"] < 1_000_000
    assert meta["best_model_source"] == "evaluation at 0 timesteps"
    assert [e["timesteps"] for e in meta["evaluations"]] == [0]
    assert no_temp_files(run)
    monkeypatch.undo()
    load_method(str(run / "final_model.zip"))


def _entry_point() -> Path:
    if not ENTRY_POINT.exists():
        pytest.skip("the formation-env script is not installed beside this Python")
    return ENTRY_POINT


def test_entry_point_reports_a_usage_error_in_one_line(tmp_path):
    proc = subprocess.run([str(_entry_point()), "train", "--num-envs", "0"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "formation-env train: argument --num-envs: must be >= 1, got 0 (see formation-env train --help)"]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_entry_point_sigint_during_training_exits_130_with_a_loadable_model(tmp_path, sig):
    from agents.evaluation import load_method

    (tmp_path / "tiny.json").write_text(json.dumps(TINY))
    # a child of a background job may inherit SIGINT ignored: restore the default, so Python
    # turns it into KeyboardInterrupt as in a terminal
    proc = subprocess.Popen(
        [str(_entry_point()), "train", "--config", "tiny.json", "--timesteps", "100000000", "--num-envs", "2",
         "--out", "run"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 60
        while not (tmp_path / "run" / "tb").exists():  # learn() has started
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()  # (never wait on a child that trains for 10^8 steps)
                pytest.fail(f"learn() did not start within 60 s: {proc.communicate(timeout=60)}")
            time.sleep(0.05)
        time.sleep(0.5)
        proc.send_signal(sig)  # SIGTERM: what kill and cluster schedulers send
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "formation-env train: interrupted after" in err and "Traceback" not in err
    meta = strict_load(tmp_path / "run" / "final_model.json")
    assert meta["interrupted"] is True and meta["timesteps_done"] < 100_000_000
    assert no_temp_files(tmp_path / "run")
    load_method(str(tmp_path / "run" / "final_model.zip"))
