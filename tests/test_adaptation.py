"""Issue 14's pieces: robots the training never drives (robot sets, test_robots,
train_robots), observations with a history, and their way through train / evaluate."""

import json
import warnings

import numpy as np
import pytest
from api_battery import check_every_face

from agents.evaluation import PolicySpec, load_method, read_sidecar, rollout
from formation_env import ConfigError
from formation_env.envs import observation
from formation_env.envs.core import FormationCore
from formation_env.envs.sb3 import make_vec_env
from formation_env.envs.scenarios import HELD_OUT_ROBOTS, SCENARIOS, TRAIN_ROBOTS
from formation_env.robot import PRESETS, preset_theta
from formation_env.sim.simulator import BatchSimulator, Randomization

LAYERS = ("velocity", "compensation", "residual")
warnings.filterwarnings("ignore", message="ignoring unknown reset option")


# ---------------------------------------------------------------- robot sets
@pytest.mark.parametrize("sets, message", [
    ("pioneer2", "must be a list of robot sets"),
    ([3], r"robot_sets\[0\] must be a preset name"),
    ([()], r"robot_sets\[0\] must be a preset name"),
    (["pioneer2", ("pioneer2", "nope", "pioneer2")], r"robot_sets\[1\]: unknown robot preset 'nope'"),
])
def test_bad_robot_sets_are_one_line_config_errors(sets, message):
    with pytest.raises(ConfigError, match=message) as info:
        Randomization(robot_sets=sets)
    assert "\n" not in str(info.value)


def test_a_robot_set_of_the_wrong_size_is_refused_when_the_simulator_is_built():
    r = Randomization(robot_sets=[("pioneer2", "pioneer3dx")])
    with pytest.raises(ConfigError, match=r"robot_sets\[0\] names 2 robots; the simulator has 3"):
        BatchSimulator(2, randomization=r)


def test_each_episode_drives_one_of_the_sets_keyed_by_seed_and_episode_only():
    sets = ("pioneer2", ("pioneer3dx", "pioneer2", "khepera3"))
    r = Randomization(robot_sets=sets)
    batch = BatchSimulator(64, randomization=r)
    batch.reset(np.zeros((3, 3)), seed=7)
    table = r.robot_table(3)
    picks = r.robot_set_index(batch.seeds, np.zeros(64, np.uint64))
    assert np.array_equal(batch.theta, table[picks])  # theta_scale 0: exactly the presets
    assert set(picks.tolist()) == {0, 1}  # both drawn in 64 episodes
    assert np.array_equal(batch.theta[5, 2], preset_theta("khepera3")) == (picks[5] == 1)
    for k in (0, 13, 63):  # formation k alone, seeded 7 + k: the same robots
        one = BatchSimulator(1, randomization=r)
        one.reset(np.zeros((3, 3)), seed=7 + k)
        assert np.array_equal(one.theta[0], batch.theta[k])
    batch.reset(np.zeros((3, 3)))  # the next episode draws again, from its own counter
    again = r.robot_set_index(batch.seeds, np.ones(64, np.uint64))
    assert np.array_equal(batch.theta, table[again]) and not np.array_equal(again, picks)


def test_an_explicit_theta_wins_over_the_robot_sets():
    sim = BatchSimulator(2, randomization=Randomization(robot_sets=["pioneer2"]))
    sim.reset(np.zeros((3, 3)), seed=0, theta=np.tile(preset_theta("robulab10"), (3, 1)))
    assert np.array_equal(sim.theta[1, 0], preset_theta("robulab10"))


def test_test_robots_drives_only_held_out_robots_and_train_robots_never_does():
    test = SCENARIOS["test_robots"].randomization
    names = {n for s in test.robot_sets for n in s}
    assert names == set(HELD_OUT_ROBOTS)
    assert any(len(set(s)) == 3 for s in test.robot_sets)  # mixed formations included
    train = SCENARIOS["train_robots"].randomization
    assert {n for s in train.robot_sets for n in s} == set(TRAIN_ROBOTS)
    assert not set(TRAIN_ROBOTS) & set(HELD_OUT_ROBOTS)
    # which held-out robots lie outside every training preset's box (preset theta times
    # U(1 - s, 1 + s), componentwise): extrapolation for two, interpolation for one
    s = train.theta_scale

    def inside(th, preset):
        lo, hi = np.sort(np.stack([preset * (1 - s), preset * (1 + s)]), axis=0)
        return bool(np.all((lo <= th) & (th <= hi)))

    covered = {n: any(inside(preset_theta(n), preset_theta(p)) for p in TRAIN_ROBOTS)
               for n in HELD_OUT_ROBOTS}
    assert covered == {"pioneer3dx": False, "pioneer2": False, "pioneer2_computer": True}
    # and the env draws within +-theta_scale of the held-out presets
    core = FormationCore(40, scenario="test_robots", action_layer="residual")
    core.reset(seed=3)
    theta = core.sim.theta
    ref = test.robot_table(3)[test.robot_set_index(core.sim.seeds, np.zeros(40, np.uint64))]
    assert np.all(np.abs(theta / ref - 1.0) <= test.theta_scale + 1e-12)


def test_every_compensator_starts_from_the_nominal_estimates_not_the_driven_robot():
    core = FormationCore(4, scenario="test_robots", action_layer="residual", estimate_error=-0.4)
    assert np.array_equal(core._controller.compensator.theta0, 0.6 * core.robot.theta)
    core.reset(seed=0)
    # the same episodes on the nominal robots: the estimates at the start are the same
    # (the update at t = 0 sees only measured signals), so nothing told it the robot
    nominal = SCENARIOS["test_robots"].replace(randomization=Randomization(init_offset=(0.1, 0.1, 0.1)))
    twin = FormationCore(4, scenario=nominal, action_layer="residual", estimate_error=-0.4)
    twin.reset(seed=0)
    assert np.array_equal(core.theta_hat, twin.theta_hat)
    assert not np.allclose(core.sim.theta, twin.sim.theta)
    assert FormationCore(1, action_layer="velocity").theta_hat is None


def test_presets_in_the_scenarios_exist():
    for sc in ("test_robots", "train_robots"):
        for names in SCENARIOS[sc].randomization.robot_sets:
            assert set(names) <= set(PRESETS)


# ---------------------------------------------------------------- obs_history
def _random_run(core, steps, seed=0):
    rng = np.random.default_rng(seed)
    frames = [core._frame.copy()]
    for _ in range(steps):
        core.step(rng.uniform(-1, 1, (core.n, 3, 2)))
        frames.append(core._frame.copy())
    return frames


@pytest.mark.parametrize("layer", LAYERS)
def test_history_holds_the_last_frames_fields_most_recent_first(layer):
    h = 3
    core = FormationCore(2, scenario="train", action_layer=layer, obs_history=h)
    plain = FormationCore(2, scenario="train", action_layer=layer)
    index, d = observation.history_index(layer), core.frame_dim
    k = index.size
    assert [f.name for f in observation.history_fields(layer)] == [
        n for n in observation.HISTORY_FIELDS if n in {f.name for f in observation.fields(layer)}]
    assert core.obs_dim == d + h * k == observation.obs_dim(layer, h)
    obs = core.reset(seed=1)
    plain.reset(seed=1)
    assert obs.shape == (2, 3, d + h * k) and not obs[..., d:].any()  # nothing before the start
    frames = _random_run(core, 5)
    _random_run(plain, 5)
    obs = core.obs
    assert np.array_equal(obs[..., :d], plain.obs)  # the frame is today's observation, bit for bit
    for j in range(h):
        assert np.array_equal(obs[..., d + j * k:d + (j + 1) * k], frames[-2 - j][..., index])


def test_a_partial_reset_clears_only_its_formations_history():
    core = FormationCore(3, scenario="train", action_layer="residual", obs_history=2)
    core.reset(seed=0)
    frames = _random_run(core, 4)
    d, index = core.frame_dim, observation.history_index("residual")
    before = core.obs
    core.restart(indices=np.array([1]))
    after = core.obs
    assert after is before  # written into the step's array, as the faces expect
    assert not after[1, :, d:].any()
    assert np.array_equal(after[0, :, d:d + index.size], frames[-2][0][..., index])
    core.step(np.zeros((3, 3, 2)))  # formation 1's first history step: its reset frame
    assert np.array_equal(core.obs[1, :, d:d + index.size], after[1][..., index])


@pytest.mark.parametrize("value", [-1, 1.5, True, "2"])
def test_a_bad_obs_history_is_a_config_error(value):
    with pytest.raises(ConfigError, match="obs_history"):
        FormationCore(1, obs_history=value)


@pytest.mark.parametrize("layer", LAYERS)
def test_the_checkers_pass_with_a_history(layer):
    kwargs = {"action_layer": layer, "scenario": "test_robots", "obs_history": 4}
    check_every_face(kwargs, parallel_cycles=60, aec_cycles=20)
    venv = make_vec_env(2, **kwargs)
    assert venv.observation_space.shape == (observation.obs_dim(layer, 4),)
    assert venv.reset().shape == (6, observation.obs_dim(layer, 4))


def test_history_is_the_same_whatever_the_batch_size():
    big = make_vec_env(5, scenario="train", action_layer="compensation", obs_history=3)
    big.seed(11)
    big.reset()
    one = make_vec_env(1, scenario="train", action_layer="compensation", obs_history=3)
    one.seed(14)  # formation 3 of the big batch
    one.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):
        a = rng.uniform(-1, 1, (15, 2)).astype(np.float32)
        ob, *_ = big.step(a)
        o1, *_ = one.step(a[9:12])
    assert np.array_equal(ob[9:12], o1)


# ---------------------------------------------------------------- train / evaluate
def test_a_history_policy_trains_and_evaluates_with_its_history(tmp_path):
    from agents.train import TrainConfig, train

    cfg = TrainConfig(layer="compensation", scenario="train_robots", obs_history=2, timesteps=1536,
                      num_envs=2, eval_every=1536, eval_episodes=1, checkpoints=0,
                      algo_kwargs={"n_steps": 256, "batch_size": 384})
    best = train(cfg, tmp_path, ["--obs-history", "2"])
    meta = json.loads(best.with_suffix(".json").read_text())
    assert meta["config"]["obs_history"] == 2
    assert read_sidecar(best.with_suffix(".json")).obs_history == 2
    method = load_method(str(best))
    assert method.env_kwargs["obs_history"] == 2
    assert method.model.observation_space.shape == (observation.obs_dim("compensation", 2),)
    out = rollout(method, "test_robots", num_seeds=1)
    assert np.isfinite(out["IAE_P"]).all()
    from formation_env.cli import UsageError

    with pytest.raises(UsageError, match="--obs-history 3 contradicts sidecar"):
        load_method(str(best), given=PolicySpec(obs_history=3))
    bad = dict(meta, config=dict(meta["config"], obs_history="two"))
    best.with_suffix(".json").write_text(json.dumps(bad))
    with pytest.raises(UsageError, match='"obs_history" must be an integer >= 0'):
        load_method(str(best))


def test_a_recorded_adaptive_run_has_its_estimates_and_the_true_theta(tmp_path):
    from agents.plots import adaptation_figure

    runs = {name: rollout(load_method(name), "test_robots", num_seeds=1, record=True)["run"]
            for name in ("adaptive", "none")}
    run = runs["adaptive"]
    assert run.theta_hat.shape == run.theta.shape == (len(run.t), 3, 6)
    assert not np.allclose(run.theta_hat[-1], run.theta_hat[0])  # it adapted
    assert runs["none"].theta_hat is None
    path = adaptation_figure(runs, "adaptive", "none", "a test", tmp_path / "a.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="has no estimates"):
        adaptation_figure(runs, "none", "adaptive", "x", tmp_path / "b.png")


# ---------------------------------------------------------------- recurrent policies
def test_a_recurrent_policy_trains_and_evaluation_carries_its_state(tmp_path):
    pytest.importorskip("sb3_contrib")  # the zoo extra's (scripts/test.sh installs it)
    from agents.evaluation import zip_algorithms
    from agents.train import TrainConfig, train

    cfg = TrainConfig(algo="recurrent_ppo", layer="compensation", scenario="train_robots", timesteps=1536,
                      num_envs=2, eval_every=1536, eval_episodes=2, checkpoints=0,
                      algo_kwargs={"n_steps": 256, "batch_size": 384})
    best = train(cfg, tmp_path, [])
    assert zip_algorithms(best) == ("recurrent_ppo",)
    method = load_method(str(best))
    assert method.recurrent and method.env_kwargs["action_layer"] == "compensation"
    # SB3's own evaluation loop (evaluate_policy's state handling) on the same episode
    venv = make_vec_env(1, scenario="test_robots", action_layer="compensation")
    venv.seed(5)
    obs, state, starts = venv.reset(), None, np.ones(3, dtype=bool)
    expected, observed = [], []
    for _ in range(40):
        action, state = method.model.predict(obs, state=state, episode_start=starts, deterministic=True)
        expected.append(action)
        observed.append(obs)
        obs, _, starts, _ = venv.step(action)
    method.reset_state()
    got = [method.act(observed[0])] + [method.act(o, np.zeros(3, dtype=bool)) for o in observed[1:]]
    np.testing.assert_array_equal(np.array(got), np.array(expected))
    # the state matters: restarting it every step gives other actions
    fresh = [method.act(o, np.ones(3, dtype=bool)) for o in observed]
    assert not np.array_equal(np.array(fresh), np.array(expected))
    # the sidecar's validation of this model is what rollout gives on the validation seeds
    from agents.runs import VALIDATION_SEED

    meta = json.loads(best.with_suffix(".json").read_text())
    runs = rollout(method, "train_robots", num_seeds=2, seed0=VALIDATION_SEED)
    entry = [e for e in meta["evaluations"] if e["timesteps"] == meta["model"]["timesteps"]][-1]
    assert float(np.mean(runs["IAE_P"])) == pytest.approx(entry["IAE_P"], rel=1e-12)


def test_recurrent_ppo_without_sb3_contrib_is_one_clear_error(monkeypatch):
    import sys

    from agents.models import algo_class

    monkeypatch.setitem(sys.modules, "sb3_contrib", None)
    with pytest.raises(ConfigError, match="algo recurrent_ppo needs sb3-contrib"):
        algo_class("recurrent_ppo")


def test_the_sidecar_says_whether_the_code_was_its_commit(tmp_path):
    import subprocess

    from agents.runs import git_state

    assert git_state(tmp_path) == {}  # not a checkout
    run = lambda *a: subprocess.run(["git", *a], cwd=tmp_path, check=True, capture_output=True)  # noqa: E731
    run("init", "-q")
    (tmp_path / "code.py").write_text("x = 1\n")
    run("add", "code.py")
    run("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c")
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=tmp_path, capture_output=True, text=True).stdout
    assert git_state(tmp_path) == {"git_commit": head.strip(), "git_dirty": False}
    (tmp_path / "new.py").write_text("")  # untracked files do not change the code that ran
    assert git_state(tmp_path)["git_dirty"] is False
    (tmp_path / "code.py").write_text("x = 2\n")
    assert git_state(tmp_path)["git_dirty"] is True
