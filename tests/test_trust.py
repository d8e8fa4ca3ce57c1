"""Trust: a rejected input changes nothing, bad arguments raise ConfigError naming them,
any non-negative int seed works, and the faces agree on misuse."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import formation_env
from formation_env.envs.core import FormationCore
from formation_env.envs.sb3 import make_vec_env
from formation_env.envs.scenarios import Scenario
from formation_env.errors import ConfigError, InputError, ResetNeeded
from formation_env.robot.params import ActuatorLimits, RobotParams

LAYERS = ("velocity", "compensation", "residual")


def snapshot(obj: object, prefix: str = "core", seen: set | None = None, depth: int = 0) -> dict:
    """Copies of every numpy array reachable from ``obj``'s attributes (and tuples of them),
    keyed by path: the whole mutable state of a core, its simulator, plans and compensator."""
    seen = set() if seen is None else seen
    out: dict[str, np.ndarray] = {}
    if id(obj) in seen or depth > 6:
        return out
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        out[prefix] = obj.copy()
    elif isinstance(obj, (tuple, list)):
        for i, v in enumerate(obj):
            out.update(snapshot(v, f"{prefix}[{i}]", seen, depth + 1))
    elif hasattr(obj, "__dict__") and type(obj).__module__.startswith(("formation_env", "baselines")):
        for name, v in vars(obj).items():
            out.update(snapshot(v, f"{prefix}.{name}", seen, depth + 1))
    return out


def assert_same_state(before: dict, after: dict) -> None:
    assert before.keys() == after.keys()
    for key, arr in before.items():
        np.testing.assert_array_equal(after[key], arr, err_msg=key)
        assert after[key].dtype == arr.dtype, key


def _run(venv, steps: int, nan_at: int | None = None) -> list[np.ndarray]:
    obs = []
    for s in range(steps):
        if s == nan_at:
            before = snapshot(venv.core)
            bad = np.zeros((venv.num_envs, 2))
            bad[-1, 0] = np.nan
            with pytest.raises(InputError, match="NaN or inf"):
                venv.step(bad)
            assert_same_state(before, snapshot(venv.core))
        o, r, d, _ = venv.step(np.full((venv.num_envs, 2), 0.1))
        obs.append(np.concatenate([o.ravel(), r, d]))
    return obs


@pytest.mark.parametrize("layer", LAYERS)
def test_a_rejected_step_at_a_payload_event_changes_nothing(layer):
    """The issue's case: a NaN action at the step where formation 7's payload is due used
    to apply the event anyway (and again at the next valid step: th1 x 1.3956^2)."""
    def make():
        v = make_vec_env(8, scenario="test_payload", action_layer=layer)
        v.seed(10)
        v.reset()
        return v

    ref, test = make(), make()
    due = int(test.core.sim._ep.payload_at[7])
    assert 0 < due < 600
    a = _run(ref, due + 3)
    b = _run(test, due + 3, nan_at=due)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(ref.core.sim.theta, test.core.sim.theta)


def test_a_rejected_step_next_to_partial_resets_changes_nothing():
    """At the velocity layer a constant action drives formations into failures, so partial
    resets happen around the rejected steps; the run equals one that never saw them."""
    def make():
        v = make_vec_env(6, scenario="train", action_layer="velocity")
        v.seed(3)
        v.reset()
        return v

    ref, test = make(), make()
    a = _run(ref, 120)
    resets = sum(int(x[-6 * 3:].sum()) for x in a)
    assert resets > 0  # the run did reset some formations
    b = _run(test, 120, nan_at=60)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_a_rejected_reset_changes_nothing():
    core = FormationCore(4, scenario="train", action_layer="residual")
    core.reset(seed=5)
    core.step(np.zeros((4, 3, 2)))
    before = snapshot(core)
    with pytest.raises(InputError, match="seed"):
        core.reset(seed=-1, options={"scenario": "test_payload"})
    with pytest.raises(ConfigError, match="unknown scenario"):
        core.reset(seed=1, options={"scenario": "mars"})
    with pytest.raises(InputError, match="indices"):
        core.reset(indices=[1, 7])
    with pytest.raises(InputError, match="options"):
        core.reset(options="test_payload")
    for repeated in ([1, 1], [0, 2, 2], [3, 0, 3]):  # sorted (the fast path) and not
        with pytest.raises(InputError, match="distinct"):
            core.reset(indices=repeated)
    with pytest.raises(InputError, match="integers"):
        core.reset(indices=[0.5])  # was formation 0
    assert_same_state(before, snapshot(core))
    assert core.scenario.name == "train"


# ---------------------------------------------------------------- arguments
BAD_ARGUMENTS = [
    ({"residual_scale": (np.nan, 1.0)}, "residual_scale"),
    ({"residual_scale": (0.2,)}, "residual_scale"),
    ({"residual_scale": (0.2, -1.0)}, "residual_scale"),
    ({"reward": 3.0}, "reward"),
    ({"reward": {"pose": np.nan}}, "pose"),
    ({"reward": {"failure": np.inf}}, "failure"),
    ({"reward": {"colour": 1.0}}, "colour"),
    ({"reward": {"shape": "2"}}, "shape"),
    ({"collision_distance": -1.0}, "collision_distance"),
    ({"collision_distance": np.nan}, "collision_distance"),
    ({"collision_distance": np.inf}, "collision_distance"),
    ({"divergence_error": 0.0}, "divergence_error"),
    ({"divergence_error": -2.0}, "divergence_error"),
    ({"divergence_error": np.nan}, "divergence_error"),
    ({"max_cycles": 2.7}, "max_cycles"),
    ({"max_cycles": 0}, "max_cycles"),
    ({"max_cycles": "600"}, "max_cycles"),
    ({"max_cycles": True}, "max_cycles"),
    ({"kappa": 1e6}, "kappa"),
    ({"kappa": 20.0}, "kappa"),
    ({"kappa": (1.3,) * 5}, "kappa"),
    ({"kappa": (1.3,) * 5 + (np.nan,)}, "kappa"),
    ({"kappa": -1.0}, "kappa"),
    ({"kappa": "big"}, "kappa"),
    ({"estimate_error": np.nan}, "estimate_error"),
    ({"estimate_error": -1.0}, "estimate_error"),
    ({"dt": "0.1"}, "dt"),
    ({"dt": 0.0}, "dt"),
    ({"substeps": 2.5}, "substeps"),
    ({"robot": "marsrover"}, "marsrover"),
    ({"robot": 3}, "robot"),
    ({"robot": ["pioneer2", "pioneer2", (0.3, 0.2)]}, "robot\\[2\\]"),
    ({"robot": ["pioneer2", "pioneer2", (0.3, -0.2, 0, 1, 0, 1)]}, "theta2"),
    ({"residual_base": "adaptiv"}, "residual_base"),
    ({"action_layer": ["velocity"]}, "action_layer"),
    ({"scenario": 7}, "scenario"),
    ({"colour": "red"}, "colour"),
    ({"render_mode": "tv"}, "render_mode"),
]


@pytest.mark.parametrize(("kwargs", "name"), BAD_ARGUMENTS, ids=[str(k) for k, _ in BAD_ARGUMENTS])
@pytest.mark.parametrize("face", ["parallel_env", "gymnasium.make", "make_vec_env"])
def test_bad_arguments_raise_a_config_error_naming_them(face, kwargs, name):
    kwargs = {"action_layer": "residual", **kwargs}
    with pytest.raises(ConfigError, match=name) as info:
        if face == "parallel_env":
            formation_env.parallel_env(**kwargs)
        elif face == "gymnasium.make":
            gymnasium.make("formation_env/Formation-v0", **kwargs)
        else:
            make_vec_env(2, **kwargs)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"plan": "random", "plan_kwargs": {"colour": 1}}, "colour"),
    ({"plan": "spiral"}, "spiral"),
    ({"duration": np.nan}, "duration"),
    ({"duration": 0.0}, "duration"),
    ({"plan_kwargs": [1]}, "plan_kwargs"),
    ({"randomization": {"theta_scale": 0.1}}, "randomization"),
])
def test_bad_scenarios_are_refused_when_made(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        Scenario("mine", **kwargs)


@pytest.mark.parametrize("layer", ["velocity", "compensation"])
def test_layers_that_scale_actions_by_the_limits_refuse_infinite_limits(layer):
    with pytest.raises(ConfigError, match="finite velocity limits"):
        formation_env.parallel_env(action_layer=layer, robot=RobotParams(limits=ActuatorLimits.none()))


def test_the_residual_layer_without_limits_runs_and_observes_its_velocities():
    env = formation_env.parallel_env(action_layer="residual", robot=RobotParams(limits=ActuatorLimits.none()))
    env.reset(seed=0)
    for _ in range(50):
        obs, _, term, trunc, _ = env.step({a: np.zeros(2) for a in env.agents})
    assert not any(term.values()) and not any(trunc.values())
    speed = np.array([o[16] for o in obs.values()])
    assert np.all(np.isfinite(speed)) and np.all(speed > 0.05)  # observed in m/s, not 0 x inf


def test_what_users_type_is_accepted():
    by_name = FormationCore(1, robot="robulab10")
    np.testing.assert_array_equal(by_name.robot.theta, RobotParams.from_presets("robulab10").theta)
    mixed = FormationCore(1, robot=["pioneer2", "pioneer3dx", "khepera3"])
    assert mixed.robot.theta[2, 0] == formation_env.PRESETS["khepera3"][0]
    own = FormationCore(1, robot=["pioneer2", "pioneer2", (0.3, 0.25, 0.0, 1.0, 0.0, 1.0)])
    np.testing.assert_array_equal(own.robot.theta[2], [0.3, 0.25, 0.0, 1.0, 0.0, 1.0])
    np.testing.assert_array_equal(own.robot.theta[0], formation_env.PRESETS["pioneer2"])
    core = FormationCore(1, reward={"velocity": 0.5})
    assert core.reward_weights.velocity == 0.5 and core.reward_weights.pose == 1.0
    assert FormationCore(1, max_cycles=600.0).max_cycles == 600

    scalar = FormationCore(1, action_layer="residual", kappa=0.9)
    full = FormationCore(1, action_layer="residual", kappa=(0.9,) * 6)
    assert scalar.kappa == full.kappa
    a, b = scalar.reset(seed=1), full.reset(seed=1)
    for _ in range(30):
        a, *_ = scalar.step(np.zeros((1, 3, 2)))
        b, *_ = full.step(np.zeros((1, 3, 2)))
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("layer", LAYERS)
def test_the_largest_accepted_kappa_keeps_observations_and_rewards_finite(layer):
    core = FormationCore(1, scenario="train", action_layer=layer, kappa=19.9)
    obs = core.reset(seed=0)
    for _ in range(200):
        obs, reward, term, trunc, _ = core.step(np.full((1, 3, 2), 0.5))
        assert np.isfinite(obs).all() and np.isfinite(reward).all()
        if term[0] or trunc[0]:
            obs = core.reset()


def test_a_rejected_setting_changes_nothing():
    env = formation_env.parallel_env(max_cycles=50)
    with pytest.raises(ConfigError, match="max_cycles"):
        env.max_cycles = 2.7
    assert env.max_cycles == 50
    venv = make_vec_env(2)
    with pytest.raises(ConfigError, match="max_cycles"):
        venv.set_attr("max_cycles", -3)
    with pytest.raises(ConfigError, match="cannot set 'max_cycle'"):
        venv.set_attr("max_cycle", 10)
    assert venv.core.max_cycles == 600 and not hasattr(venv.core, "max_cycle")


def test_set_attr_scenario_takes_effect_at_the_next_auto_reset():
    venv = make_vec_env(2, scenario="paper", max_cycles=5)
    venv.seed(0)
    venv.reset()
    venv.set_attr("scenario", "test_payload")
    assert venv.core.max_cycles == 5
    for _ in range(5):
        venv.step(np.zeros((6, 2)))  # the episodes end and restart on test_payload
    assert (venv.core.sim._ep.payload_at >= 0).all()


# ---------------------------------------------------------------- seeds
@pytest.mark.parametrize(("noise_method", "expected", "single"), [
    # measured on the commit before the seed change (2d58123); the default noise then
    ("box-muller", {"velocity": 433.34574082060135, "residual": 787.0825897105024}, 8.2283957216423),
    # the ziggurat, the default from issue 12 on
    ("ziggurat", {"velocity": 431.30316705597943, "residual": 780.6175099607572}, 8.266545255784877),
])
def test_seeds_that_worked_before_keep_their_numbers(noise_method, expected, single):
    """Fingerprints of seeded runs on the noisy train scenario, per noise method: a change
    of any number (noise, dynamics, observation) must be deliberate."""
    for layer, value in expected.items():
        v = make_vec_env(3, scenario="train", action_layer=layer, noise_method=noise_method)
        v.seed(123456789)
        o = v.reset()
        acc = [o.astype(np.float64).sum()]
        for _ in range(20):
            o, r, _, _ = v.step(np.full((9, 2), 0.3, np.float32))
            acc += [o.astype(np.float64).sum(), r.astype(np.float64).sum()]
        assert float(np.sum(acc)) == value, layer
    e = formation_env.parallel_env(scenario="train", action_layer="compensation", noise_method=noise_method)
    o, _ = e.reset(seed=2**62)
    assert float(sum(x.astype(np.float64).sum() for x in o.values())) == single


@pytest.mark.parametrize(("noise_method", "expected"), [
    # float64 state, v_d and measured pose sums after 20 steps, measured on 48c6bc9 (the
    # Box-Muller default then; noise_method="box-muller" kept them to the bit) until the
    # integrator's and the paths' sin, cos became geometry.kernels.sin_cos (issue 12,
    # 2026-12-22): the residual's sums moved in their last bits then (before: box-muller
    # 0x1.94ed2e26f06e5p+2, 0x1.eb8300dabb663p+0, 0x1.f566a280952c8p+1; ziggurat
    # 0x1.91756aadcd5bap+2, 0x1.c9d97185b7abcp+0, 0x1.01488afff269dp+2), the velocity's did not
    ("box-muller", {"velocity": ("0x1.2d0b6acff6ee3p+4", None, "0x1.783bf94810bcbp+3"),
                    "residual": ("0x1.94ed2e26f06e9p+2", "0x1.eb8300dabb629p+0", "0x1.f566a280952ccp+1")}),
    ("ziggurat", {"velocity": ("0x1.2d0b6acff6ee3p+4", None, "0x1.7ab520c5c6c28p+3"),
                  "residual": ("0x1.91756aadcd5b7p+2", "0x1.c9d97185b7aabp+0", "0x1.01488afff269ap+2")}),
])
def test_float64_fingerprints_of_the_noisy_train_scenario(noise_method, expected):
    """The float32 fingerprints above cannot see a change of one ulp in float64 (it almost
    never moves a float32): these sums can, so the state, the control layer's v_d and the
    measurement under heading noise are pinned to the bit."""
    for layer, (state, v_d, pose) in expected.items():
        v = make_vec_env(3, scenario="train", action_layer=layer, noise_method=noise_method)
        v.seed(123456789)
        v.reset()
        for _ in range(20):
            v.step(np.full((9, 2), 0.3, np.float32))
        s = v.core.signals
        assert float(v.core.sim._state.sum()).hex() == state, layer
        assert float(s["pose"].sum()).hex() == pose, layer
        if v_d is not None:
            assert float(s["v_d"].sum()).hex() == v_d, layer


def test_the_default_noise_method_is_the_ziggurat():
    assert formation_env.parallel_env(scenario="test_noise").unwrapped.core.sim.noise_method == "ziggurat"


@pytest.mark.parametrize("seed", [2**63 - 1, 2**64 - 2, 2**64, 2**64 + 5, 10**30])
def test_any_non_negative_int_seed_works_on_every_face(seed):
    env = formation_env.parallel_env(scenario="train")
    obs, _ = env.reset(seed=seed)
    obs_again, _ = env.reset(seed=seed)
    for a in obs:
        np.testing.assert_array_equal(obs[a], obs_again[a])
    g = gymnasium.make("formation_env/Formation-v0", scenario="train")
    g_obs, _ = g.reset(seed=seed)
    np.testing.assert_array_equal(g_obs, np.concatenate([obs[a] for a in env.possible_agents]))
    venv = make_vec_env(4, scenario="train")
    venv.seed(seed)
    v_obs = venv.reset()
    np.testing.assert_array_equal(v_obs[:3], g_obs.reshape(3, -1))
    # formation k of the batch is a single env seeded seed + k (modulo 2**64 below 2**64)
    if seed + 3 < 2**64:
        single = make_vec_env(1, scenario="train")
        single.seed(seed + 3)
        np.testing.assert_array_equal(single.reset(), v_obs[9:])


def test_big_seeds_are_distinct_streams():
    env = formation_env.parallel_env(scenario="train")
    firsts = [env.reset(seed=s)[0]["robot_0"] for s in (0, 2**64, 2**64 + 1, 2**65)]
    assert len({f.tobytes() for f in firsts}) == 4


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True, 2**64 * -1])
def test_bad_seeds_are_refused_everywhere(seed):
    with pytest.raises(InputError, match="seed"):
        formation_env.parallel_env().reset(seed=seed)
    with pytest.raises(InputError, match="seed"):
        make_vec_env(2).seed(seed)
    with pytest.raises(InputError, match="seed"):
        make_vec_env(2, eval_seed=seed)
    with pytest.raises(InputError, match="seed"):
        gymnasium.make("formation_env/Formation-v0").reset(seed=seed)


# ---------------------------------------------------------------- misuse
def test_the_faces_agree_on_stepping_before_reset_and_after_the_end():
    par = formation_env.parallel_env(max_cycles=3)
    gym_env = gymnasium.make("formation_env/Formation-v0", max_cycles=3).unwrapped
    for step in (lambda: par.step({a: np.zeros(2) for a in par.possible_agents}),
                 lambda: gym_env.step(np.zeros(6))):
        with pytest.raises(ResetNeeded, match="before reset"):
            step()
    with pytest.raises(gymnasium.error.ResetNeeded):
        gym_env.step(np.zeros(6))
    par.reset(seed=0)
    gym_env.reset(seed=0)
    for _ in range(3):
        par.step({a: np.zeros(2) for a in par.agents})
        *_, truncated, _ = gym_env.step(np.zeros(6))
    assert truncated
    for step in (lambda: par.step({a: np.zeros(2) for a in par.possible_agents}),
                 lambda: gym_env.step(np.zeros(6))):
        with pytest.raises(ResetNeeded, match="finished episode"):
            step()
    with pytest.raises(ResetNeeded, match="before reset"):
        FormationCore(1).step(np.zeros((1, 3, 2)))
    with pytest.raises(ResetNeeded, match="before reset"):
        formation_env.parallel_env(render_mode="rgb_array").render()


@pytest.mark.parametrize("action", [None, "fast", [[0.0, 0.0]] * 2, np.zeros(5), {"u": 1},
                                    np.zeros(6, complex)])
def test_junk_actions_are_input_errors(action):
    g = gymnasium.make("formation_env/Formation-v0").unwrapped
    g.reset(seed=0)
    venv = make_vec_env(1)
    venv.reset()
    before = snapshot(g.core), snapshot(venv.core)
    with pytest.raises(InputError):
        g.step(action)
    with pytest.raises(InputError):
        venv.step(action)
    assert_same_state(before[0], snapshot(g.core))
    assert_same_state(before[1], snapshot(venv.core))


def test_a_time_limit_shorter_than_the_episode_is_named():
    env = gymnasium.make("formation_env/Formation-v0", max_cycles=1000)
    with pytest.warns(UserWarning, match="max_episode_steps=1000"):
        env.reset(seed=0)
    env = gymnasium.make("formation_env/Formation-v0")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="max_cycles=900"):
        env.reset(seed=0, options={"scenario": Scenario("long", duration=90.0)})


def test_robot_params_check_their_limits_and_complex_input_is_refused():
    with pytest.raises(ConfigError, match="ActuatorLimits"):
        RobotParams(limits=3)
    with pytest.raises(InputError, match="real"):
        RobotParams(theta=np.ones(6) + 1j)
    core = FormationCore(1)
    core.reset(seed=0)
    with pytest.raises(InputError, match="real"):
        core.step(np.zeros((1, 3, 2), complex))
    env = formation_env.parallel_env()
    env.reset(seed=0)
    before = snapshot(env.core)
    with pytest.raises(InputError, match="real"):
        env.step({a: np.zeros(2, complex) for a in env.agents})
    assert_same_state(before, snapshot(env.core))
    env.step({a: np.zeros(2, np.int64) for a in env.agents})  # ints are fine


def test_a_ragged_list_is_an_input_error_naming_the_argument():
    from formation_env.validation import as_finite_array

    with pytest.raises(InputError, match="x must be numeric"):
        as_finite_array([[1.0, 2.0], [3.0]], "x")
