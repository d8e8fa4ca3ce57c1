"""The on-line planning layer in the env: obstacle scenarios, contact, constraint infos, the
three analytical planners (none, scheduled, reactive) and their references."""

import numpy as np
import pytest
from api_battery import check_every_face

import formation_env
from formation_env import ConfigError
from formation_env.envs.core import FormationCore
from formation_env.envs.sb3 import make_vec_env
from formation_env.obstacles.constants import COLUMN_SHAPE, ROBOT_RADIUS
from formation_env.online import ONLINE_PLANNERS, ReactivePlanner

OBSTACLE_SCENARIOS = ("corridor", "gap", "obstacle_field", "paper_obstacles")


def run(core: FormationCore, steps: int | None = None, record: bool = False) -> dict:
    """Step ``core`` (every formation, zero actions) until each one's episode ends (or
    ``steps``); returns the per-step signals and outputs when ``record``."""
    rec: dict[str, list] = {"q_des": [], "q_des_dot": [], "q": [], "v_ref": [], "reward": [], "state": [],
                            "clearance": []}
    alive = np.ones(core.n, dtype=bool)
    k = 0
    while alive.any() and (steps is None or k < steps):
        core.advance(np.zeros((core.n, 3, 2)))
        k += 1
        if record:
            s = core.signals
            for name in ("q_des", "q_des_dot", "q", "v_ref"):
                rec[name].append(s[name].copy())
            rec["reward"].append(core.outputs.reward.copy())
            rec["state"].append(core._world.state.copy())
            rec["clearance"].append(core._world.clearance.copy())
        alive &= ~(core.outputs.terminated | core.outputs.truncated)
    return {k: np.array(v) for k, v in rec.items()}


def outcome(scenario: str, planner: str, seeds: range, layer: str = "residual") -> np.ndarray:
    """(len(seeds),) bool: the episode reached its end without touching anything."""
    ok = []
    for seed in seeds:
        core = FormationCore(1, scenario=scenario, action_layer=layer, online_planner=planner)
        core.reset(seed=seed)
        run(core)
        ok.append(bool(core.outputs.truncated[0]))
    return np.array(ok)


def test_scheduled_on_paper_obstacles_is_the_paper_run_and_passes_them():
    """The same run to 1e-9 (the obstacles change nothing but the reward's proximity term,
    weighted 0 here: the rewards are equal too)."""
    no_proximity = {"proximity": 0.0}
    paper = FormationCore(1, scenario="paper", action_layer="residual", reward=no_proximity)
    paper.reset(seed=0)
    a = run(paper, record=True)
    core = FormationCore(1, scenario="paper_obstacles", action_layer="residual", online_planner="scheduled",
                         reward=no_proximity)
    core.reset(seed=0)
    b = run(core, record=True)
    assert len(a["q"]) == len(b["q"]) == 600 and core.outputs.truncated[0]
    for name in ("q", "q_des", "q_des_dot", "v_ref", "reward"):
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-9, err_msg=name)
    m = core.episode_metrics()
    assert m["obstacle_collision"][0] == 0 and m["min_clearance"][0] > 0.1
    assert core.obstacles[0].num_obstacles > 0


def test_scheduled_on_paper_obstacles_without_its_obstacles_is_the_paper_run_to_the_reward():
    from formation_env.envs.scenarios import Scenario
    from formation_env.obstacles import Obstacles
    from formation_env.obstacles.scenes import SCENES, Scene

    def removed(seeds, episodes, dt):
        scene = SCENES["paper_obstacles"](seeds, episodes, dt)
        return Scene(scene.plan, tuple(Obstacles() for _ in scene.obstacles), scene.schedule)

    paper = FormationCore(1, scenario="paper", action_layer="residual")
    paper.reset(seed=0)
    core = FormationCore(1, scenario=Scenario("no_obstacles", scene=removed, duration=60.0),
                         action_layer="residual", online_planner="scheduled")
    core.reset(seed=0)
    a, b = run(paper, record=True), run(core, record=True)
    for name in ("q", "q_des", "q_des_dot", "v_ref", "reward"):
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-9, err_msg=name)


def test_without_the_schedule_the_paper_obstacles_are_hit():
    core = FormationCore(1, scenario="paper_obstacles", action_layer="residual", online_planner="none")
    core.reset(seed=0)
    run(core)
    m = core.episode_metrics()
    assert core.outputs.terminated[0] and core.outputs.collision[0] and m["obstacle_collision"][0] == 1
    assert m["min_clearance"][0] < 0
    assert core.outputs.reward[0, 0] < -core.reward_weights.failure + 1e-6  # the failure penalty


@pytest.mark.parametrize("scenario", ["gap", "corridor"])
def test_reactive_passes_where_none_collides(scenario):
    seeds = range(10**6, 10**6 + 10)
    assert outcome(scenario, "reactive", seeds).mean() >= 0.9
    assert outcome(scenario, "none", seeds).mean() <= 0.1


def test_contact_and_constraint_values_agree_with_the_geometry():
    """The kernel's clearance is each true robot position's distance to the obstacles minus
    the footprint radius (formation_env.obstacles' numpy queries: an independent path)."""
    core = FormationCore(2, scenario="obstacle_field", action_layer="residual", online_planner="none")
    core.reset(seed=3)
    for _ in range(40):
        core.advance(np.zeros((2, 3, 2)))
        values, violation = core.constraints()
        pos = core.sim.positions.reshape(2, 3, 2)
        for n, obs in enumerate(core.obstacles):
            np.testing.assert_allclose(values[n], ROBOT_RADIUS - obs.distance(pos[n]), atol=1e-12)
            assert violation[n] == (values[n] > 0).any()


def test_infos_carry_the_constraints_on_every_face():
    env = formation_env.parallel_env(scenario="gap", action_layer="residual")
    env.reset(seed=1)
    _, _, _, _, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    for i, a in enumerate(env.possible_agents):
        assert infos[a]["constraint_values"].shape == (1,) and infos[a]["constraint_violation"] == 0
        assert infos[a]["constraint_values"][0] == pytest.approx(-env.core._world.clearance[0, i])
    venv = make_vec_env(2, scenario="gap", action_layer="residual")
    venv.seed(1)
    venv.reset()
    _, _, _, vinfos = venv.step(np.zeros((6, 2), np.float32))
    assert [i["constraint_values"].shape for i in vinfos] == [(1,)] * 6
    for scenario, extra in (("gap", {"constraint_values", "constraint_violation"}), ("paper", set())):
        ended = make_vec_env(2, scenario=scenario, action_layer="residual", max_cycles=2)
        ended.seed(1)
        ended.reset()
        ended.step(np.zeros((6, 2), np.float32))
        seen, restart = [], ended.core.restart

        def recorded(*args, indices=None, seen=seen, core=ended.core, restart=restart, **kwargs):
            seen.append(core.episode_metrics(indices))  # the metrics before the restart zeroes them
            return restart(*args, indices=indices, **kwargs)

        ended.core.restart = recorded
        _, _, dones, vinfos = ended.step(np.zeros((6, 2), np.float32))  # truncated: the terminal keys too
        assert dones.all() and len({id(i) for i in vinfos}) == 6
        for slot, info in enumerate(vinfos):
            assert info["episode_metrics"] == {k: v[slot // 3] for k, v in seen[0].items()}
        keys = {"terminal_observation", "TimeLimit.truncated", "episode_metrics", "episode"} | extra
        assert all(set(i) == keys for i in vinfos)
    plain = formation_env.parallel_env(scenario="paper")
    plain.reset(seed=1)
    assert plain.step({a: np.zeros(2, np.float32) for a in plain.agents})[4] == {a: {} for a in plain.agents}


def test_reactive_references_are_differentiable_and_rate_limited():
    """q_des_dot is the exact rate of the references the planner hands on (the line plans'
    own parts are linear in t, the planner's are semi-implicit Euler: the backward
    difference), and the offset and blend keep their rate and acceleration bounds."""
    settings = ReactivePlanner()
    core = FormationCore(1, scenario="gap", action_layer="residual", online_planner="reactive")
    core.reset(seed=10**6 + 2)
    r = run(core, record=True)
    dt = core.dt
    state = r["state"][:, 0]
    assert np.abs(state[:, 0]).max() > 0.3 and state[:, 1].max() > 0.3  # it did shift and narrow
    diff = np.diff(r["q_des"][:, 0], axis=0) / dt
    rate = r["q_des_dot"][1:, 0]
    for j in (0, 1, 3, 4, 5):
        np.testing.assert_allclose(diff[:, j], rate[:, j], rtol=0, atol=1e-9, err_msg=f"q_des[{j}]")
    assert np.abs(state[:, 2]).max() <= settings.offset_rate + 1e-12
    assert np.abs(state[:, 3]).max() <= settings.blend_rate + 1e-12
    assert np.abs(np.diff(state[:, 2]) / dt).max() <= settings.offset_acc + 1e-9
    assert np.abs(np.diff(state[:, 3]) / dt).max() <= settings.blend_acc + 1e-9
    assert (state[:, 1] >= 0).all() and (state[:, 1] <= 1).all()
    shape = r["q_des"][:, 0, 3:]
    blend = state[:, 1:2]
    np.testing.assert_allclose(shape, (1 - blend) * shape[:1] + blend * np.array(COLUMN_SHAPE), atol=1e-12)


def test_the_same_formation_gets_the_same_numbers_whatever_the_batch():
    alone = FormationCore(1, scenario="obstacle_field", action_layer="residual", online_planner="reactive")
    alone.reset(seed=11)
    a = run(alone, steps=150, record=True)
    batch = FormationCore(3, scenario="obstacle_field", action_layer="residual", online_planner="reactive")
    batch.reset(seed=10)  # formation 1 gets seed 11
    b = run(batch, steps=150, record=True)
    for name in a:
        np.testing.assert_array_equal(b[name][:, 1], a[name][:, 0], err_msg=name)


def test_partial_resets_switch_between_scenes_and_plain_scenarios():
    core = FormationCore(3, scenario="paper", action_layer="residual", online_planner="reactive")
    core.reset(seed=0)
    assert not core.has_obstacles and core.constraints() is None
    core.reset(indices=[1], options={"scenario": "obstacle_field"})
    assert core.has_obstacles
    counts = core._world.counts
    assert counts[1].sum() > 0 and counts[0].sum() == counts[2].sum() == 0
    assert np.isinf(core._world.clearance[[0, 2]]).all()
    core.reset(indices=[2], options={"scenario": "corridor"})  # walls: the arrays grow, rows kept
    assert core._world.counts[1].sum() > 0 and core._world.counts[2, 1] > 0
    core.advance(np.zeros((3, 3, 2)))
    assert np.isfinite(core.signals["q_des"]).all()
    core.reset(options={"scenario": "paper"})  # a full reset without a scene: no obstacle work
    assert not core.has_obstacles


@pytest.mark.parametrize("scenario", OBSTACLE_SCENARIOS)
def test_checkers_on_obstacle_scenarios(scenario):
    check_every_face({"action_layer": "residual", "scenario": scenario, "online_planner": "reactive"},
                     parallel_cycles=60, aec_cycles=20)


def test_bad_settings_are_config_errors():
    with pytest.raises(ConfigError, match="unknown online_planner 'magic'; known: none, scheduled, reactive"):
        FormationCore(1, online_planner="magic")
    with pytest.raises(ConfigError, match=r"unknown reactive_planner setting\(s\) \['speed'\]"):
        FormationCore(1, reactive_planner={"speed": 1.0})
    with pytest.raises(ConfigError, match="offset_step"):
        ReactivePlanner(offset_step=0.3)
    with pytest.raises(ConfigError, match="margin"):
        ReactivePlanner(margin=-0.1)
    with pytest.raises(ConfigError, match="samples_ahead"):
        ReactivePlanner(samples_ahead=0)
    assert list(ONLINE_PLANNERS) == ["none", "scheduled", "reactive"]


# ---------------------------------------------------------------- planning and control layers
@pytest.mark.parametrize("layer", ["planning", "control"])
@pytest.mark.parametrize("scenario", OBSTACLE_SCENARIOS)
def test_checkers_on_the_planning_and_control_layers(layer, scenario):
    check_every_face({"action_layer": layer, "scenario": scenario}, parallel_cycles=40, aec_cycles=15)


@pytest.mark.parametrize("scenario", ["paper", "gap"])
def test_a_zero_planning_action_is_the_paper_controller_on_the_plan(scenario):
    """planning with a = 0 keeps the off-line references: the same run as the residual
    layer's zero residual (adaptive compensation), to the bit."""
    a = FormationCore(1, scenario=scenario, action_layer="residual")
    b = FormationCore(1, scenario=scenario, action_layer="planning")
    a.reset(seed=5)
    b.reset(seed=5)
    ra, rb = run(a, record=True), run(b, record=True)
    for name in ("q", "q_des", "q_des_dot", "v_ref", "reward"):
        np.testing.assert_array_equal(rb[name], ra[name], err_msg=name)


def test_planning_actions_are_targets_followed_within_the_limits():
    settings = ReactivePlanner()
    core = FormationCore(1, scenario="paper", action_layer="planning")
    core.reset(seed=0)
    action = np.zeros((1, 3, 2))
    action[0, :, 0] = (0.2, 0.3, 0.4)  # mean 0.3: o -> 0.3 offset_max
    action[0, :, 1] = (0.5, 0.5, 2.0)  # clipped to 1 each, then the mean 2 / 3
    states = []
    for _ in range(300):
        core.advance(action)
        states.append(core._world.state[0].copy())
    state = np.array(states)
    assert state[-1, 0] == pytest.approx(0.3 * settings.offset_max, abs=1e-3)
    assert state[-1, 1] == pytest.approx(2.0 / 3.0, abs=1e-3)
    assert np.abs(state[:, 2]).max() <= settings.offset_rate + 1e-12
    assert np.abs(np.diff(state[:, 2])).max() / core.dt <= settings.offset_acc + 1e-9
    plan_q, _ = core.plan(core.sim.t)
    psi = plan_q[0, 2]
    left = np.array([-np.cos(psi), np.sin(psi)])
    np.testing.assert_allclose(core.signals["q_des"][0, :2], plan_q[0, :2] + state[-1, 0] * left, atol=1e-12)


def test_the_control_layer_turns_point_velocities_into_v_d_by_k_r_inverse():
    """With no compensation beneath, v_ref is v_d = [forward, left / a] * 0.5 m/s (eq. 2 in
    the robot's frame), clipped to the servo limits."""
    from formation_env.envs.constants import CONTROL_POINT_SPEED

    core = FormationCore(2, scenario="paper", action_layer="control", residual_base="none")
    core.reset(seed=0)
    rng = np.random.default_rng(0)
    a = core.robot.a
    for _ in range(20):
        action = rng.uniform(-1.2, 1.2, (2, 3, 2))
        core.advance(action)
        clipped = np.clip(action, -1, 1)
        v_d = np.stack([clipped[..., 0] * CONTROL_POINT_SPEED, clipped[..., 1] * CONTROL_POINT_SPEED / a], -1)
        np.testing.assert_allclose(core.signals["v_d"], v_d, atol=1e-12)
        v_ref = np.clip(v_d, -core.ref_max, core.ref_max)
        np.testing.assert_allclose(core.signals["v_ref"], v_ref, atol=1e-12)
        np.testing.assert_allclose(core.signals["v_err"], v_d - core.signals["velocity"], atol=1e-12)


def test_the_obstacle_observation_block_matches_the_geometry():
    """The nearest-K block and the lidar equal formation_env.obstacles' numpy queries on the
    measured poses (an independent loop over the same per-point kernels' numpy API, and
    argsort there, insertion here), scaled as extra_fields says; the path error is q_err
    turned into the path frame."""
    from formation_env.envs.observation import extra_fields

    core = FormationCore(2, scenario="obstacle_field", action_layer="planning", obstacle_obs=3, lidar_rays=8,
                         lidar_range=2.5)
    core.reset(seed=7)
    for _ in range(60):
        core.advance(np.zeros((2, 3, 2)))
    obs, s = core.obs, core.signals
    f = {x.name: x for x in extra_fields("planning", 3, 8)}
    pose = s["pose"]
    for n, obstacles in enumerate(core.obstacles):
        size = max(s["q_des"][n, 3], s["q_des"][n, 4])
        rel, dist, mask = obstacles.nearest_k(pose[n], 3)
        block = obs[n][:, f["obstacles"].index].reshape(3, 3, 4)
        np.testing.assert_allclose(block[..., :2], np.clip(rel / size, -10, 10), atol=1e-5)
        np.testing.assert_allclose(block[..., 2], dist / size, atol=1e-5)
        np.testing.assert_array_equal(block[..., 3], mask)
        lidar = obstacles.lidar(pose[n], 8, 2.5) / 2.5
        np.testing.assert_allclose(obs[n][:, f["lidar"].index], lidar, atol=1e-5)
        psi = s["q_des"][n, 2]
        along = s["q_err"][n, 0] * np.sin(psi) + s["q_err"][n, 1] * np.cos(psi)
        left = -s["q_err"][n, 0] * np.cos(psi) + s["q_err"][n, 1] * np.sin(psi)
        np.testing.assert_allclose(obs[n][:, f["path_error"].index], [[along, left]] * 3, atol=1e-5)
    assert core.obs_dim == f["lidar"].offset + 8


def test_planning_layer_settings_are_checked():
    with pytest.raises(ConfigError, match="online_planner must be 'none' or 'scheduled'"):
        FormationCore(1, action_layer="planning", online_planner="reactive")
    with pytest.raises(ConfigError, match="obstacle_obs"):
        FormationCore(1, action_layer="planning", obstacle_obs=-1)
    assert FormationCore(1, action_layer="planning").obstacle_obs == 4
    assert FormationCore(1, action_layer="residual").obs_dim == FormationCore(1, action_layer="residual",
                                                                                  scenario="gap").obs_dim


def test_the_mixed_training_scene_is_its_parts_formation_by_formation():
    from formation_env.obstacles.scenes import MIXED, SCENES

    seeds = np.arange(40, dtype=np.uint64)
    episodes = np.zeros(40, np.uint64)
    mixed = SCENES["mixed"](seeds, episodes, 0.1)
    kinds = set()
    for k in range(40):
        for name in MIXED:
            alone = SCENES[name](seeds[k:k + 1], episodes[k:k + 1], 0.1)
            if alone.obstacles[0] == mixed.obstacles[k]:
                kinds.add(name)
                q_a, _ = alone.plan(np.array([3.0]))
                q_m, _ = mixed.plan.select([k])(np.array([3.0]))
                np.testing.assert_array_equal(q_m, q_a)
                break
        else:
            raise AssertionError(f"formation {k}'s scene is none of {MIXED}")
    assert kinds == set(MIXED)


# ---------------------------------------------------------------- the obstacle suite
def test_wilson_interval_matches_the_closed_form_tables():
    from agents.stats import wilson_ci95

    assert wilson_ci95(0, 20) == pytest.approx((0.0, 0.1611), abs=1e-4)
    assert wilson_ci95(20, 20) == pytest.approx((0.8389, 1.0), abs=1e-4)
    assert wilson_ci95(10, 20) == pytest.approx((0.2993, 0.7007), abs=1e-4)
    with pytest.raises(ValueError):
        wilson_ci95(3, 2)


def test_benchmark_suite_obstacles_writes_its_table_and_json(tmp_path):
    import json

    from agents.benchmark import main

    assert main(["--suite", "obstacles", "--scenario", "gap", "--seeds", "2", "--no-shipped", "--out",
                 str(tmp_path), "--json", str(tmp_path / "o.json")]) == 0
    data = json.loads((tmp_path / "o.json").read_text())
    rows = {r["method"]: r for r in data["results"]}
    assert set(rows) == {"none", "scheduled", "reactive"} and data["suite"] == "obstacles"
    assert rows["reactive"]["success"]["rate"] == 1.0 and rows["reactive"]["collision"]["rate"] == 0.0
    assert rows["none"]["collision"]["rate"] == 1.0
    assert "| gap | reactive | 100% [" in (tmp_path / "benchmark_obstacles.md").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--suite", "obstacles", "--scenario", "paper"], "--scenario paper: not an obstacle scenario"),
    (["--scenario", "gap"], "--scenario gap: an obstacle scenario; run it with --suite obstacles"),
    (["--suite", "obstacles", "--no-figures"], "--no-figures and --noise-method are for --suite"),
])
def test_benchmark_suite_usage_errors(argv, message, tmp_path):
    from agents.benchmark import main
    from formation_env.cli import UsageError

    with pytest.raises(UsageError, match=message.replace("(", r"\(")):
        main([*argv, "--out", str(tmp_path / "o")])
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------- review findings, pinned
def test_the_reactive_offsets_always_include_the_plan_itself():
    with pytest.raises(ConfigError, match="offsets include 0"):
        ReactivePlanner(offset_max=0.3, offset_step=0.2)  # -0.3, -0.1, 0.1, 0.3: no 0
    core = FormationCore(1, scenario="paper_obstacles", action_layer="residual", online_planner="reactive",
                         reactive_planner={"offset_max": 1.2, "offset_step": 0.4})
    core.reset(seed=0)
    run(core, steps=60)  # 6 s: no obstacle near yet
    assert core._world.state[0, 0] == 0.0 and core.obstacle_metrics()["deviation_P"][0] == 0.0


def test_observation_settings_are_read_only():
    core = FormationCore(1, action_layer="planning")
    with pytest.raises(AttributeError):
        core.lidar_rays = 20  # the observation's size and the step's writes follow it


def test_a_partial_reset_at_the_control_layer_observes_what_a_fresh_one_does():
    a = FormationCore(2, scenario="corridor", action_layer="control")
    a.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(30):
        a.advance(rng.uniform(-1, 1, (2, 3, 2)))
    a.reset(seed=5, indices=[1])
    b = FormationCore(2, scenario="corridor", action_layer="control")
    b.reset(seed=5)  # formation 1 gets seed 5 + 1, episode 0, as a.reset(seed=5, indices=[1]) gave it
    np.testing.assert_array_equal(a.obs[1], b.obs[1])


def test_deviation_is_measured_without_obstacles_too():
    core = FormationCore(2, scenario="paper", action_layer="planning")
    core.reset(seed=0)
    core.reset(indices=[1], options={"scenario": "gap"})
    action = np.zeros((2, 3, 2))
    action[:, :, 0] = 0.5
    for _ in range(100):
        core.advance(action)
    m = core.episode_metrics()
    assert m["deviation_P"][0] > 1.0 and m["deviation_P"][0] == pytest.approx(m["deviation_P"][1])
    assert np.isnan(m["deviation_S"][0]) and m["deviation_S"][1] == 0.0


@pytest.mark.parametrize("argv, message", [
    (["--policy", "reactive=x.zip"], "--policy reactive: a built-in method of the obstacle suite"),
    (["--json", "agents/policies/ppo_planning.json"], "--json agents/policies/ppo_planning.json"),
])
def test_the_obstacle_suite_protects_its_methods_and_files(argv, message, tmp_path, monkeypatch):
    from agents.benchmark import main
    from formation_env.cli import UsageError

    (tmp_path / "x.zip").write_bytes(b"")
    monkeypatch.chdir(tmp_path)
    argv = [a.replace("agents/policies/ppo_planning.json", str(
        __import__("agents.benchmark", fromlist=["LEARNED_PLANNING"]).LEARNED_PLANNING["learned_planning"]
        .with_suffix(".json"))) for a in argv]
    with pytest.raises(UsageError, match=message.split(" agents/")[0]):
        main(["--suite", "obstacles", *argv, "--out", str(tmp_path / "o")])
    assert not (tmp_path / "o").exists()
