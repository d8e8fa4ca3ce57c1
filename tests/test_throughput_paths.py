"""The fast paths of the env step keep their numbers: in-kernel sensor noise (Box-Muller and
the ziggurat), payload events applied in the kernel, noise drawn only for the formations
measured, and the throughput benchmark's scenario selection."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from rng_reference import GOLDEN, MASK, counter_base, mix

import formation_env
from formation_env.envs import kernels as k
from formation_env.envs.sb3 import make_vec_env
from formation_env.envs.scenarios import SCENARIOS
from formation_env.errors import ConfigError
from formation_env.robot.dynamics import coefficients
from formation_env.sim import rng
from formation_env.sim.simulator import PAYLOAD_THETA_INDICES

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"


@pytest.fixture(params=rng.NOISE_METHODS)
def noise_method(request):
    return request.param


@pytest.mark.parametrize("layer", ["velocity", "residual"])
def test_the_kernels_noise_is_the_simulators_measurement_noise(noise_method, layer):
    """Every measured pose and velocity is the true state plus measurement_noise() of that
    step, to the bit: the kernel draws the same numbers as the numpy API."""
    venv = make_vec_env(5, scenario="train", action_layer=layer, noise_method=noise_method)
    assert venv.core.sim.noise_method == noise_method
    venv.seed(7)
    venv.reset()
    core, sim = venv.core, venv.core.sim
    actions = np.random.default_rng(0).uniform(-0.5, 0.5, (12, 15, 2))
    for t, a in enumerate(actions):
        if t:
            venv.step(a)
        noise = sim.measurement_noise()
        assert noise is not None and np.abs(noise).max() > 0
        s = core.signals
        pose, vel = sim.measure()  # the numpy API: true state + measurement_noise()
        np.testing.assert_array_equal(s["pose"], pose)
        np.testing.assert_array_equal(s["velocity"], vel)


@given(st.floats(-0.2499, 0.2499))
def test_the_small_angle_cos_sin_is_libm_to_two_ulp(e):
    from formation_env.geometry.kernels import small_angle_cos_sin

    c, s = small_angle_cos_sin(e)
    assert abs(c - math.cos(e)) <= 2 * math.ulp(math.cos(e))
    assert abs(s - math.sin(e)) <= 2 * math.ulp(math.sin(e))


def test_v_d_under_heading_noise_is_the_control_layers_at_the_measured_pose(noise_method):
    """The kernel turns the integrator's (cos, sin) of each heading by its noise instead of
    calling cos and sin of the measured heading: v_d (eqs. 6, J^-1, eq. 2) still equals the
    numpy control layer's at the measured pose, to rounding."""
    from formation_env.control.law import robot_velocities

    venv = make_vec_env(6, scenario="test_noise", action_layer="residual", noise_method=noise_method)
    venv.seed(3)
    venv.reset()
    core = venv.core
    ctrl = core._controller.control
    for a in np.random.default_rng(1).uniform(-1, 1, (5, 18, 2)):
        venv.step(a)
        s = core.signals
        assert np.abs(s["pose"][..., 2] - core.sim.pose[..., 2]).max() > 1e-4  # the noise is there
        want = robot_velocities(s["q"], ctrl(s["q"], s["q_des"], s["q_des_dot"]), s["pose"][..., 2],
                                core.sim._a)
        np.testing.assert_allclose(s["v_d"], want, rtol=0, atol=1e-12)


def test_the_two_noise_methods_draw_different_numbers_of_the_same_counters():
    seeds = np.arange(50, dtype=np.uint64)
    bm = rng.sensor_normal(seeds, 2, 9, 15, "box-muller")
    zig = rng.sensor_normal(seeds, 2, 9, 15, "ziggurat")
    np.testing.assert_array_equal(bm, rng.normal(seeds, 2, 9, rng.STREAM_NOISE, 15))
    assert not np.any(bm == zig)
    with pytest.raises(ConfigError, match="noise method"):
        rng.sensor_normal(seeds, 0, 0, 15, "polar")


def test_an_unknown_sensor_noise_setting_is_a_config_error():
    with pytest.raises(ConfigError, match="noise_method 'polar'"):
        formation_env.parallel_env(scenario="test_noise", noise_method="polar")


def test_formation_k_of_a_batch_is_the_single_env_seeded_s_plus_k_with_the_ziggurat():
    venv = make_vec_env(3, scenario="train", action_layer="compensation", noise_method="ziggurat")
    venv.seed(40)
    obs = [venv.reset()]
    actions = np.random.default_rng(2).uniform(-1, 1, (25, 9, 2)).astype(np.float32)
    obs += [venv.step(a)[0] for a in actions]
    env = formation_env.parallel_env(scenario="train", action_layer="compensation", noise_method="ziggurat")
    single = [np.stack(list(env.reset(seed=42)[0].values()))]
    for a in actions:
        single.append(np.stack(list(env.step({f"robot_{i}": a[6 + i] for i in range(3)})[0].values())))
    np.testing.assert_array_equal(np.stack(single), np.stack(obs)[:, 6:9])


def test_a_partial_reset_observes_only_the_reset_formations():
    """The reset's observation draws noise for the reset rows only; the others keep their
    numbers (their noise is of the step they are at, not redrawn)."""
    venv = make_vec_env(6, scenario="test_noise", action_layer="velocity")
    venv.seed(1)
    venv.reset()
    venv.step(np.zeros((18, 2)))
    core = venv.core
    before = core.obs.copy()
    signals = {name: np.array(v) for name, v in core.signals.items()}
    core.restart(indices=np.array([2, 4]))
    keep = np.array([0, 1, 3, 5])
    np.testing.assert_array_equal(core.obs[keep], before[keep])
    for name in ("pose", "velocity", "q_err"):
        np.testing.assert_array_equal(core.signals[name][keep], signals[name][keep])
    assert not np.array_equal(core.obs[[2, 4]], before[[2, 4]])


@pytest.mark.parametrize("layer", ["velocity", "residual"])
def test_the_kernel_applies_each_payload_event_once_at_its_step(layer):
    # no episode ends (an auto-reset would draw new theta): zero actions, no divergence limit
    venv = make_vec_env(4, scenario="test_payload", action_layer=layer, divergence_error=np.inf)
    venv.seed(5)
    venv.reset()
    sim = venv.core.sim
    nominal, at, factor = sim.theta, sim._ep.payload_at.copy(), sim._ep.payload_factor.copy()
    assert (at > 0).all()
    for _ in range(int(at.max()) + 3):
        due = sim._ep.step == at  # applied by this step's kernel call, before it integrates
        venv.step(np.zeros((12, 2)))
        expected = nominal.copy()
        done = sim._ep.step > at
        expected[np.ix_(done, range(3), PAYLOAD_THETA_INDICES)] *= factor[done, None, None]
        np.testing.assert_array_equal(sim.theta, expected)
        np.testing.assert_array_equal(sim._coef, coefficients(expected))
        if due.any():
            assert done[due].all()


def test_payload_events_in_the_kernel_match_the_simulators_own():
    """The env's robots (events applied in the kernel) move exactly as a BatchSimulator
    stepped through its API (events applied by apply_events) with the same v_ref."""
    venv = make_vec_env(3, scenario="test_payload", action_layer="velocity", divergence_error=np.inf)
    venv.seed(11)
    venv.reset()
    sim = venv.core.sim
    twin = formation_env.BatchSimulator(3, randomization=sim.randomization)
    twin.reset(sim.pose, seed=11)  # same seeds: same theta, events and offsets drawn ...
    twin._state[:] = sim._state  # ... but the env's start pose (offsets already applied)
    # every robot drives the same straight line (no collision), slower after its event
    a = np.tile([0.4, 0.0], (9, 1))
    for _ in range(int(sim._ep.payload_at.max()) + 5):
        venv.step(a)
        twin.step(venv.core.signals["v_ref"])
        np.testing.assert_array_equal(sim.theta, twin.theta)
        np.testing.assert_array_equal(sim._state, twin._state)


# ------------------------------------------------------------------ the ziggurat itself
def _ziggurat_reference(seed, episode, step, stream, lane):
    """The ziggurat of formation_env.sim.kernels in Python integers and floats."""
    from formation_env.sim.kernels import _K_WORD, _ZIG_F, _ZIG_K, _ZIG_R, _ZIG_W

    base = counter_base(seed, episode, step, stream)

    def word(c):
        return mix(base ^ (((lane + 1) * GOLDEN) & MASK) ^ ((c * int(_K_WORD)) & MASK))

    def uni(c):
        return (word(c) >> 11) * (1.0 / 2.0**53)

    c = 0
    while True:
        r = word(c)
        c += 1
        idx, negative, rabs = r & 0xFF, (r >> 8) & 1, (r >> 9) & ((1 << 52) - 1)
        x = float(rabs) * float(_ZIG_W[idx])
        if rabs < int(_ZIG_K[idx]):
            break
        if idx == 0:
            while True:
                xx = -(1.0 / _ZIG_R) * math.log1p(-uni(c))
                yy = -math.log1p(-uni(c + 1))
                c += 2
                if yy + yy > xx * xx:
                    break
            x = _ZIG_R + xx
            break
        u = uni(c)
        c += 1
        if (float(_ZIG_F[idx - 1]) - float(_ZIG_F[idx])) * u + float(_ZIG_F[idx]) < math.exp(-0.5 * x * x):
            break
    return -x if negative else x


def test_the_ziggurat_is_the_documented_algorithm_lane_by_lane():
    seeds = np.array([0, 1, 12345, 2**63 + 7, 2**64 - 1] + list(range(100, 400)), dtype=np.uint64)
    got = rng.ziggurat_normal(seeds, 3, 17, rng.STREAM_NOISE, 4)
    for n in range(seeds.size):
        for lane in range(4):
            assert got[n, lane] == _ziggurat_reference(int(seeds[n]), 3, 17, rng.STREAM_NOISE, lane)


def test_the_ziggurat_rows_with_rejected_lanes_are_the_documented_algorithm():
    """The compiled row accepts every lane's first word, then redraws the rejected lanes
    alone: rows holding a rejected lane of each kind (a wedge, and the base strip's tail,
    idx 0) match the reference in all 15 lanes."""
    from formation_env.sim.kernels import _ZIG_K

    wedge, tail = [], []
    for seed in range(60_000):
        base = counter_base(seed, 3, 17, rng.STREAM_NOISE)
        for lane in range(15):
            r = mix(base ^ (((lane + 1) * GOLDEN) & MASK))  # word 0
            idx, rabs = r & 0xFF, (r >> 9) & ((1 << 52) - 1)
            if rabs >= int(_ZIG_K[idx]):
                (tail if idx == 0 else wedge).append(seed)
        if len(wedge) >= 5 and tail:
            break
    assert len(wedge) >= 5 and tail
    seeds = np.array(wedge[:5] + tail[:1], dtype=np.uint64)
    got = rng.ziggurat_normal(seeds, 3, 17, rng.STREAM_NOISE, 15)
    for n in range(seeds.size):
        for lane in range(15):
            assert got[n, lane] == _ziggurat_reference(int(seeds[n]), 3, 17, rng.STREAM_NOISE, lane)


def test_the_ziggurat_looks_normal_in_the_bulk_and_the_tails():
    z = rng.ziggurat_normal(np.arange(400_000, dtype=np.uint64), 1, 5, rng.STREAM_NOISE, 15)
    v = z.ravel()  # 6 M draws
    assert abs(v.mean()) < 5 * 6e6 ** -0.5 and abs(v.std() - 1.0) < 2e-3
    # probabilities of bins (edges chosen so each holds a fair share), tails included
    edges = np.array([-np.inf, -4.0, -3.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 3.0, 4.0, np.inf])
    cdf = np.array([0.5 * math.erfc(-e / math.sqrt(2.0)) for e in edges])
    expected = np.diff(cdf) * v.size
    counts = np.histogram(v, edges)[0]
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert chi2 < 40.0  # 11 degrees of freedom: p ~ 4e-5
    assert (np.abs(v) > 3.6541528853610088).sum() > 0  # the tail past the base strip is drawn
    lanes = np.corrcoef(z.T) - np.eye(15)
    assert np.abs(lanes).max() < 5 / math.sqrt(z.shape[0])  # 5 sigma of an estimate


def test_the_ziggurat_of_a_formation_does_not_depend_on_the_batch():
    seeds = np.arange(300, dtype=np.uint64)
    full = rng.ziggurat_normal(seeds, np.arange(300, dtype=np.uint64), 4, rng.STREAM_NOISE, 15)
    for i in (0, 17, 299):
        np.testing.assert_array_equal(rng.ziggurat_normal(seeds[i:i + 1], i, 4, rng.STREAM_NOISE, 15),
                                      full[i:i + 1])


def test_the_kernel_config_carries_the_noise_settings(noise_method):
    env = formation_env.parallel_env(scenario="test_noise", noise_method=noise_method)
    env.reset(seed=0)
    r = env.core.scenario.randomization
    config = env.core.records.config
    expected = {"box-muller": k.NOISE_BOX_MULLER, "ziggurat": k.NOISE_ZIGGURAT}[noise_method]
    assert config.noise == rng.NOISE_METHODS.index(noise_method) + 1 == expected
    np.testing.assert_array_equal(config.noise_std, [*r.pose_noise, *r.vel_noise])
    paper = formation_env.parallel_env(scenario="paper")
    paper.reset(seed=0)
    assert paper.core.records.config.noise == k.NO_NOISE


# ------------------------------------------------------------------ the benchmark script
def _bench():
    sys.path.insert(0, str(BENCH))
    try:
        import env_throughput
    finally:
        sys.path.remove(str(BENCH))
    return env_throughput


def test_the_benchmark_selects_scenarios():
    bench = _bench()
    parse = bench.argparse.Namespace
    names = bench.scenario_names(parse(all_scenarios=True, scenario=None))
    assert names[:2] == ["paper", "train"]
    assert set(names[2:]) == {s for s in SCENARIOS if s.startswith("test_")}
    assert bench.scenario_names(parse(all_scenarios=False, scenario=None)) == ["paper"]
    assert bench.scenario_names(parse(all_scenarios=False, scenario=["train", "train"])) == ["train"]
    with pytest.raises(SystemExit, match="unknown scenario"):
        bench.scenario_names(parse(all_scenarios=False, scenario=["nope"]))


def test_the_benchmark_runs_a_scenario_without_peers(tmp_path, capsys):
    bench = _bench()
    out = bench.main(["--no-peers", "--seconds", "0.05", "--num-envs", "4", "--scenario", "test_noise",
                      "--layers", "velocity", "--json", str(tmp_path / "r.json")])
    rates = out["scenarios"]["test_noise"]["velocity"]
    assert rates["n1"] > 0 and rates["nN"] > 0
    assert "scenario test_noise" in capsys.readouterr().out
    assert (tmp_path / "r.json").exists()


class _FakeClock:
    """A clock that only the fake steps move: each call of a step advances it by that step's
    cost, so paired_rates' windows and rates are exact, whatever the host's load."""

    def __init__(self) -> None:
        self.now = 0.0
        self.log: list[str] = []

    def __call__(self) -> float:
        return self.now

    def step(self, name: str, cost_s: float, env_steps: int):
        def run() -> int:
            self.now += cost_s
            self.log.append(name)
            return env_steps
        return run


def test_paired_rates_alternate_windows_and_quote_the_median_ratio():
    """Ours: 10 env-steps per 1 ms (10,000/s); the peer: 10 per 3 ms until a "load change"
    after two pairs makes it 10 per 1 ms: per-pair ratios 3, 3, 1, 1, 1, so the quoted
    ratio is 1 (a ratio to a peer figure taken at the start would say 3). The windows
    alternate ours-peer, peer-ours, ... (so the log has 8 runs of one name, not 12)."""
    bench = _bench()
    clock = _FakeClock()
    ours = clock.step("ours", 1e-3, 10)
    cost = {"peer": 3e-3}

    def peer() -> int:
        clock.now += cost["peer"]
        clock.log.append("peer")
        if clock.log.count("peer") == 15:  # the warm-up call, then two windows of 7 calls
            cost["peer"] = 1e-3
        return 10

    out = bench.paired_rates(ours, peer, seconds=0.2, pairs=5, clock=clock)
    assert out["ours"] == pytest.approx(10_000.0)
    assert out["peer"] == pytest.approx(10_000.0)
    assert out["ratio"] == pytest.approx(1.0)
    # the per-pair range (3, 3, 1, 1, 1): an interval for the median ratio of 1 - 2 / 2^5
    assert (out["low"], out["high"]) == (pytest.approx(1.0), pytest.approx(3.0))
    assert out["coverage"] == pytest.approx(0.9375)
    runs = [name for i, name in enumerate(clock.log) if i == 0 or clock.log[i - 1] != name]
    assert runs == ["ours", "peer"] * 4  # warm-ups, then o p | p o | o p | p o | o p


def test_the_benchmark_refuses_paired_without_peers(capsys):
    with pytest.raises(SystemExit):
        _bench().main(["--paired", "--no-peers"])
    assert "--paired times the peers" in capsys.readouterr().err


def test_the_benchmark_refuses_fewer_than_three_pairs_or_pairs_unpaired(capsys):
    with pytest.raises(SystemExit):
        _bench().main(["--paired", "--pairs", "2"])
    assert "--pairs must be >= 3" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _bench().main(["--pairs", "7", "--no-peers"])
    assert "--pairs is for --paired" in capsys.readouterr().err

# ------------------------------------------------------------------ the step's records
def test_the_records_refuse_an_array_the_step_would_not_write_in_place():
    """A copy (another dtype) or another numba type (read-only, strided) would leave the core
    reading arrays the step never writes, or compile the step again: refused, naming the field."""
    core = make_vec_env(2, scenario="train", action_layer="residual").core
    core.reset(seed=0)
    rec = core.records
    reward = rec.outputs.reward
    for bad in (reward.astype(np.float32), reward[:, ::2], _frozen(reward)):
        with pytest.raises(TypeError, match="Outputs.reward"):
            k.StepRecords(rec.config, rec.robots, rec.plans, rec.control, rec.compensation, rec.signals,
                          rec.outputs._replace(reward=bad), rec.world)
    assert len(k.env_step.signatures) == 1  # one compiled step for every layer and N


def _frozen(a: np.ndarray) -> np.ndarray:
    a = a.copy()
    a.flags.writeable = False
    return a


def test_a_pickled_or_copied_core_steps_like_the_original():
    """The records (a structref, views) are rebuilt from the unpickled arrays, not copied."""
    import copy
    import pickle

    core = make_vec_env(3, scenario="test_noise", action_layer="residual").core
    core.reset(seed=4)
    core.step(np.full((3, 3, 2), 0.3))
    copies = [pickle.loads(pickle.dumps(core)), copy.deepcopy(core)]
    a = np.random.default_rng(0).uniform(-1, 1, (3, 3, 2))
    ref = core.step(a)
    for other in copies:
        got = other.step(a)
        for x, y in zip(ref[:4], got[:4], strict=True):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(other.outputs.terminated, other.step(a)[2])
        assert other.steps.tolist() == [3, 3, 3]


@pytest.mark.parametrize("layer", ["compensation", "residual"])
@pytest.mark.parametrize(("lo", "hi"), [(2, 2), (3, 1), (6, 8)])
def test_the_step_kernel_does_nothing_for_an_empty_range(layer, lo, hi):
    """env_step over formations lo..hi - 1 (a thread's block) with no formation in it: no
    error and no change (the residual's flat saturation sizes its scratch like the rest)."""
    venv = make_vec_env(4, scenario="train", action_layer=layer)
    venv.seed(0)
    venv.reset()
    core = venv.core
    state = core.sim._state.copy()
    frame = np.zeros_like(core._frame)
    assert k.env_step(True, np.ones(4, bool), np.zeros((4, 3, 2)), frame, core._records, lo, hi) == 0
    np.testing.assert_array_equal(core.sim._state, state)
    assert not frame.any()
