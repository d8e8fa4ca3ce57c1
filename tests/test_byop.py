"""Bring your own policy: README's section run as written (examples/byop_train.py, a plain SB3
script, then evaluate / benchmark / --plot on its sidecar-less zip); zips of every SB3
algorithm with Box actions without a sidecar, the algorithm read from the zip's saved data,
a hand-written sidecar; benchmark --policy with two policies and their paired differences;
the one-line errors for zips that do not fit."""

from __future__ import annotations

import io
import json
import re
import shlex
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from test_cli import assert_one_line_error, cli, nothing_runs, snapshot, strict_load  # noqa: F401 (fixtures)

from agents.cli import main
from agents.evaluation import PolicySpec, load_method, rollout, zip_algorithms
from agents.stats import mean_ci95
from formation_env.envs.sb3 import make_vec_env

ROOT = Path(__file__).resolve().parents[1]
SECTION = "## Bring your own policy"
SCRIPT_BUDGET = "3072"  # one PPO round of the script (128 steps x 24 slots); the README's is for people


def readme_commands() -> list[str]:
    """The command lines of the README's "Bring your own policy" section (its bash blocks)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    if SECTION not in text:
        pytest.fail(f"README.md has no {SECTION!r} section: the commands this test runs live there")
    section = text.split(SECTION, 1)[1].split("\n## ", 1)[0]
    code = "\n".join(re.findall(r"```bash\n(.*?)```", section, flags=re.DOTALL)).replace("\\\n", " ")
    return [line.strip() for line in code.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def _option(argv: list[str], name: str, default: str) -> str:
    return argv[argv.index(name) + 1] if name in argv else default


def test_readme_bring_your_own_policy_section_runs_as_written(tmp_path, monkeypatch, capsys):
    commands = [shlex.split(line) for line in readme_commands()]
    kinds = [(argv[0], argv[1]) for argv in commands]
    assert kinds[0] == ("python", "examples/byop_train.py")
    assert ("formation-env", "evaluate") in kinds and ("formation-env", "benchmark") in kinds
    monkeypatch.chdir(tmp_path)
    for argv in commands:
        if argv[0] == "python":  # the user's own script, as a user runs it
            args = argv[2:]
            if "--timesteps" in args:
                args[args.index("--timesteps") + 1] = SCRIPT_BUDGET
            proc = subprocess.run([sys.executable, str(ROOT / argv[1]), *args], cwd=tmp_path,
                                  capture_output=True, text=True, timeout=120)
            assert proc.returncode == 0, proc.stderr
            model = tmp_path / _option(args, "--out", "model.zip")
            assert model.is_file() and not model.with_suffix(".json").exists()  # no sidecar: the flags say
            continue
        assert argv[0] == "formation-env", argv
        code = main(argv[1:])
        out, err = capsys.readouterr()
        assert code == 0, (argv, err)
        policy = model.stem
        if argv[1] == "benchmark":
            name = _option(argv, "--policy", "").partition("=")[0]
            table = (tmp_path / _option(argv, "--out", "out/benchmark") / "benchmark.md").read_text()
            for method in ("none", "fixed", "adaptive", name):
                assert f"| paper | {method} |" in table, (method, table)
            assert (tmp_path / _option(argv, "--out", "out/benchmark") / "trajectories_paper.png").is_file()
        elif "--plot" in argv:
            plots = tmp_path / _option(argv, "--out", "out/evaluate")
            for kind in ("trajectory", "errors"):
                assert (plots / f"{policy}_paper_{kind}.png").stat().st_size > 10_000
        else:
            assert f"| paper | {policy} |" in out
    assert any("--plot" in argv for argv in commands)


# --- zips of any SB3 algorithm with Box actions, with or without a sidecar -------------------

class _Spaces(gym.Env):
    """A stand-in env with given spaces, to make models whose spaces do not fit ours."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space) -> None:
        self.observation_space, self.action_space = observation_space, action_space


def _with_policy_module(path: Path, module: str) -> bytes:
    """The zip at ``path`` with its saved policy class's module renamed (a class we do not know)."""
    out = io.BytesIO()
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "data":
                meta = json.loads(data)
                meta["policy_class"]["__module__"] = module
                data = json.dumps(meta).encode()
            dst.writestr(item, data)
    return out.getvalue()


@pytest.fixture(scope="module")
def zips(tmp_path_factory) -> dict[str, Path]:
    """Untrained models saved as plain SB3 zips (no sidecars)."""
    from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3

    root = tmp_path_factory.mktemp("zips")
    residual, compensation = (make_vec_env(1, action_layer=layer) for layer in ("residual", "compensation"))
    made = {"ppo": PPO("MlpPolicy", residual, n_steps=8, batch_size=24, device="cpu"),
            "a2c": A2C("MlpPolicy", residual, device="cpu")}
    for name, cls in (("sac", SAC), ("td3", TD3), ("ddpg", DDPG)):
        made[name] = cls("MlpPolicy", compensation, buffer_size=10, device="cpu")
    wrong_actions = {"box2": gym.spaces.Box(-2, 2, (2,), np.float32), "discrete": gym.spaces.Discrete(3)}
    for name, actions in wrong_actions.items():
        made[name] = A2C("MlpPolicy", _Spaces(residual.observation_space, actions), device="cpu")
    paths = {}
    for name, model in made.items():
        paths[name] = root / f"{name}.zip"
        model.save(paths[name])
    paths["custom"] = root / "custom.zip"
    paths["custom"].write_bytes(_with_policy_module(paths["ppo"], "my_lab.policies"))
    return paths


def _copy(zips: dict[str, Path], name: str, to: Path, as_name: str = "p.zip") -> Path:
    return Path(shutil.copy(zips[name], to / as_name))


@pytest.mark.parametrize("algo", ["a2c", "sac", "td3", "ddpg"])
def test_evaluate_runs_a_zip_of_any_box_algorithm_without_a_sidecar(cli, tmp_path, zips, algo):  # noqa: F811
    layer = "residual" if algo == "a2c" else "compensation"
    _copy(zips, algo, tmp_path, f"{algo}.zip")
    assert zip_algorithms(tmp_path / f"{algo}.zip")[0] == algo
    result = cli("evaluate", f"{algo}.zip", "--layer", layer, "--scenario", "paper", "--seeds", "1",
                 "--json", "r.json")
    assert result.code == 0, result.err
    data = strict_load(tmp_path / "r.json")
    method = data["methods"][algo]
    assert (method["algo"], method["algo_from"]) == (algo, "the zip's saved data")
    assert method["env"]["action_layer"] == layer
    assert np.isfinite(data["results"][0]["IAE_P"]["mean"])
    if algo not in ("td3", "ddpg"):
        return
    # TD3 and DDPG save the same policy, so either may load the other's zip
    other = {"td3": "ddpg", "ddpg": "td3"}[algo]
    result = cli("evaluate", f"{algo}.zip", "--layer", layer, "--algo", other, "--scenario", "paper",
                 "--seeds", "1", "--json", "r.json")
    assert result.code == 0, result.err
    assert strict_load(tmp_path / "r.json")["methods"][algo]["algo"] == other


def test_a_zip_whose_data_does_not_tell_its_algorithm_needs_algo(cli, tmp_path, zips):  # noqa: F811
    _copy(zips, "custom", tmp_path)
    assert zip_algorithms(tmp_path / "p.zip") == ()
    assert_one_line_error(cli("evaluate", "p.zip", "--layer", "residual"), "evaluate",
                          "p.zip has no sidecar p.json: give --algo (ppo | sac | a2c | td3 | ddpg")
    result = cli("evaluate", "p.zip", "--layer", "residual", "--algo", "ppo", "--scenario", "paper",
                 "--seeds", "1", "--json", "r.json")
    assert result.code == 0, result.err
    assert strict_load(tmp_path / "r.json")["methods"]["p"]["algo_from"] == "the flags"


def test_a_hand_written_sidecar_replaces_the_flags(cli, tmp_path, zips):  # noqa: F811
    _copy(zips, "a2c", tmp_path)
    (tmp_path / "p.json").write_text('{"format": 2, "config": {"algo": "a2c", "layer": "residual"}}')
    result = cli("evaluate", "p.zip", "--scenario", "paper", "--seeds", "1", "--json", "r.json")
    assert result.code == 0, result.err
    method = strict_load(tmp_path / "r.json")["methods"]["p"]
    assert method["env"] == {"action_layer": "residual", "residual_base": "adaptive",
                             "residual_scale": [0.2, 0.5]}
    assert method["settings_from"] == "sidecar p.json"
    # a flag may fill what the sidecar leaves open
    result = cli("evaluate", "p.zip", "--residual-base", "fixed", "--scenario", "paper", "--seeds", "1",
                 "--json", "r.json")
    assert result.code == 0, result.err
    assert strict_load(tmp_path / "r.json")["methods"]["p"]["env"]["residual_base"] == "fixed"


RESIDUAL = {"algo": "ppo", "layer": "residual"}
ZIP_ERRORS = {  # zip, its sidecar's config (None: no sidecar), evaluate's flags, the message
    "no_sidecar_no_flags": (
        "ppo", None, [],
        "p.zip has no sidecar p.json: give --layer (velocity | compensation | residual | planning | control: "
        "where it acts), "
        "or write the sidecar (docs/sidecar.md)"),
    "neither_layer_nor_algo": (
        "custom", None, [],
        "give --layer (velocity | compensation | residual | planning | control: where it acts) and --algo "
        "(ppo | sac"),
    "wrong_layer": (
        "ppo", None, ["--layer", "compensation"],
        "policy p.zip: its observation_space has shape (31,), but the compensation layer (the flags) gives "
        "Box(-10.0, 10.0, (29,), float32); it fits the residual layer"),
    "algo_contradicts_the_zip": (
        "ppo", None, ["--layer", "residual", "--algo", "sac"],
        "policy p.zip: algo sac (the flags), but its saved data is that of a ppo model"),
    "a2c_is_not_ppo": (
        "ppo", None, ["--layer", "residual", "--algo", "a2c"], "saved data is that of a ppo model"),
    "residual_flags_elsewhere": (
        "ppo", None, ["--layer", "compensation", "--residual-scale", "0.1", "0.2"],
        "--residual-scale: for --layer residual only, not compensation"),
    "action_bounds": (
        "box2", None, ["--layer", "residual"],
        "policy p.zip: its action_space is Box(-2.0, 2.0, (2,), float32), but the residual layer (the flags) "
        "gives Box(-1.0, 1.0, (2,), float32)"),
    "discrete_actions": (
        "discrete", None, ["--layer", "residual"], "its action_space is Discrete(3), not a Box"),
    "layer_contradicts_sidecar": (
        "ppo", RESIDUAL, ["--layer", "compensation"],
        '--layer compensation contradicts sidecar p.json (layer "residual"); drop the flag'),
    "scale_contradicts_sidecar": (
        "ppo", {**RESIDUAL, "residual_scale": [0.2, 0.5]}, ["--residual-scale", "0.2", "0.4"],
        "--residual-scale 0.2 0.4 contradicts sidecar p.json (residual_scale [0.2, 0.5])"),
    "residual_flag_on_a_compensation_sidecar": (
        "sac", {"algo": "sac", "layer": "compensation"}, ["--residual-base", "fixed"],
        "--residual-base: for the residual layer only; sidecar p.json says layer compensation"),
    "sidecar_algo_contradicts_the_zip": (
        "sac", {"algo": "td3", "layer": "compensation"}, [],
        "algo td3 (sidecar p.json), but its saved data is that of a sac model"),
    "sidecar_without_layer": (
        "ppo", {"algo": "ppo"}, [], 'sidecar p.json: "config" has no "layer" (one of velocity, compensation'),
    "json_onto_the_sidecar": (
        "ppo", None, ["--layer", "residual", "--json", "p.json"],
        "--json p.json: that is p.zip or its sidecar; write the results elsewhere"),
}


@pytest.mark.parametrize("name, sidecar, argv, message", ZIP_ERRORS.values(), ids=ZIP_ERRORS)
def test_evaluate_refuses_zips_that_do_not_fit(cli, tmp_path, zips, nothing_runs, name, sidecar, argv,  # noqa: F811
                                               message):
    _copy(zips, name, tmp_path)
    if sidecar:
        (tmp_path / "p.json").write_text(json.dumps({"format": 2, "config": sidecar}))
    before = snapshot(tmp_path)
    result = cli("evaluate", "p.zip", *argv)
    assert_one_line_error(result, "evaluate", message)
    if name == "ppo" and not argv:
        assert "--algo" not in result.err  # PPO's saved data tells it
    assert snapshot(tmp_path) == before


def test_benchmark_runs_two_policies_beside_the_built_in_methods(cli, tmp_path, zips):  # noqa: F811
    _copy(zips, "ppo", tmp_path, "mine.zip")  # no sidecar: --layer says
    _copy(zips, "a2c", tmp_path, "theirs.zip")  # a sidecar that agrees with --layer
    (tmp_path / "theirs.json").write_text('{"config": {"algo": "a2c", "layer": "residual"}}')  # format 1
    policies = ["--policy", "mine=mine.zip", "--policy", "theirs=theirs.zip", "--layer", "residual"]
    result = cli("benchmark", *policies, "--no-shipped", "--scenario", "test_theta", "--seeds", "2",
                 "--no-figures", "--out", "b", "--json", "b/b.json")
    assert result.code == 0, result.err
    data = strict_load(tmp_path / "b" / "b.json")
    rows = {r["method"]: r for r in data["results"]}
    assert list(rows) == ["none", "fixed", "adaptive", "mine", "theirs"] == list(data["methods"])
    assert data["methods"]["mine"]["settings_from"] == "the flags"
    assert data["methods"]["theirs"]["settings_from"] == "sidecar theirs.json"
    assert "| test_theta | mine |" in result.out and sorted(p.name for p in (tmp_path / "b").iterdir()) == [
        "b.json", "benchmark.csv", "benchmark.md"]
    # the paired difference is own minus adaptive, seed by seed, on the same two seeds
    reference = rollout(load_method("adaptive"), "test_theta", num_seeds=2)
    own = rollout(load_method("mine.zip", given=PolicySpec(layer="residual")), "test_theta", num_seeds=2)
    for m in ("IAE_P", "IAE_S"):
        assert rows["mine"][m]["mean"] == pytest.approx(own[m].mean())
        paired = rows["mine"]["vs_adaptive"][m]
        assert (paired["mean"], paired["ci95"]) == pytest.approx(mean_ci95(own[m] - reference[m]))
    # a sidecar at odds with the flags: which one was meant is ambiguous, so refused
    (tmp_path / "theirs.json").write_text('{"config": {"algo": "a2c", "layer": "compensation"}}')
    assert_one_line_error(cli("benchmark", *policies, "--no-shipped"), "benchmark",
                          "--layer residual contradicts sidecar theirs.json")
