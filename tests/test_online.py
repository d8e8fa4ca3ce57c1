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
    paper = FormationCore(1, scenario="paper", action_layer="residual")
    paper.reset(seed=0)
    a = run(paper, record=True)
    core = FormationCore(1, scenario="paper_obstacles", action_layer="residual", online_planner="scheduled")
    core.reset(seed=0)
    b = run(core, record=True)
    assert len(a["q"]) == len(b["q"]) == 600 and core.outputs.truncated[0]
    for name in ("q", "q_des", "q_des_dot", "v_ref", "reward"):
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-9, err_msg=name)
    m = core.episode_metrics()
    assert m["obstacle_collision"][0] == 0 and m["min_clearance"][0] > 0.1
    assert core.obstacles[0].num_obstacles > 0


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
