"""Batched simulator: batch-size independence, seeding, partial resets, events, inputs."""

import numpy as np
import pytest

from formation_env import BatchSimulator, InputError, Randomization, RobotParams
from formation_env.errors import ConfigError
from formation_env.sim.simulator import PAYLOAD_THETA_INDICES

RAND = Randomization(theta_scale=0.4, payload_prob=0.5, payload_time=(0.5, 2.0),
                     pose_noise=(0.01, 0.01, 0.02), vel_noise=(0.01, 0.02),
                     init_offset=(0.1, 0.1, 0.2))
POSE0 = np.array([[0.0, 0.6, 0.0], [-0.5, -0.3, 0.0], [0.5, -0.3, 0.0]])


def v_ref_at(k, n, offset=0):
    """A deterministic, formation-dependent input sequence (formation index + offset)."""
    i = np.arange(n)[:, None] + offset
    u = 0.3 + 0.2 * np.sin(0.1 * k + i)
    w = 0.8 * np.cos(0.07 * k + 2 * i)
    return np.stack([np.broadcast_to(u, (n, 3)), np.broadcast_to(w, (n, 3))], -1)


def rollout(n, seed, steps=40, offset=0):
    sim = BatchSimulator(n, randomization=RAND)
    sim.reset(POSE0, seed=seed)
    out = []
    for k in range(steps):
        sim.step(v_ref_at(k, n, offset))
        pose, vel = sim.measure()
        out.append(np.concatenate([pose.reshape(n, -1), vel.reshape(n, -1)], -1))
    return np.stack(out, 1), sim


@pytest.mark.parametrize("n", [64, 300])
def test_formation_k_is_bit_identical_whatever_the_batch_size(n):
    big, sim_big = rollout(n, seed=7)
    for k in (0, 1, 17, n - 1):
        small, sim_small = rollout(1, seed=7 + k, offset=k)
        np.testing.assert_array_equal(big[k], small[0])
        np.testing.assert_array_equal(sim_big.theta[k], sim_small.theta[0])


def test_same_seed_same_numbers_different_seed_different():
    a, _ = rollout(4, seed=3)
    b, _ = rollout(4, seed=3)
    c, _ = rollout(4, seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert not np.array_equal(a[0], a[1])  # formations of a batch differ


def test_partial_reset_continues_each_formations_own_stream():
    sim = BatchSimulator(3, randomization=RAND)
    sim.reset(POSE0, seed=10)
    sim.reset(POSE0, indices=[1])  # formation 1 starts its episode 1
    sim.reset(POSE0, indices=np.array([False, False, True]))
    assert list(sim.episodes) == [0, 1, 1]
    solo = BatchSimulator(1, randomization=RAND)
    solo.reset(POSE0, seed=11)
    solo.reset(POSE0)
    np.testing.assert_array_equal(solo.theta[0], sim.theta[1])
    np.testing.assert_array_equal(solo.pose[0], sim.pose[1])
    assert not np.array_equal(sim.theta[0], sim.theta[1])


def test_theta_randomisation_stays_within_its_range():
    sim = BatchSimulator(2000, randomization=Randomization(theta_scale=0.4))
    sim.reset(POSE0, seed=0)
    ratio = sim.theta / RobotParams().theta
    assert ratio.min() >= 0.6 and ratio.max() <= 1.4
    assert ratio.min() < 0.61 and ratio.max() > 1.39
    assert abs(ratio.mean() - 1.0) < 0.01


def test_payload_event_scales_mass_terms_at_its_time():
    rand = Randomization(payload_prob=1.0, payload_time=(1.0, 1.0), payload_scale=(1.5, 1.5))
    sim = BatchSimulator(2, randomization=rand)
    sim.reset(POSE0, seed=0)
    before = sim.theta
    for _ in range(10):
        sim.step(np.zeros((2, 3, 2)))
    np.testing.assert_array_equal(sim.theta, before)  # the step at t = 1.0 s applies it
    sim.step(np.zeros((2, 3, 2)))
    after = sim.theta
    np.testing.assert_allclose(after[..., PAYLOAD_THETA_INDICES], 1.5 * before[..., PAYLOAD_THETA_INDICES])
    np.testing.assert_array_equal(after[..., [3, 5]], before[..., [3, 5]])
    for _ in range(20):
        sim.step(np.zeros((2, 3, 2)))
    np.testing.assert_array_equal(sim.theta, after)  # applied once only


@pytest.mark.parametrize("method", ["box-muller", "ziggurat"])
def test_noise_is_zero_mean_with_the_configured_std_and_repeatable(method):
    rand = Randomization(pose_noise=(0.02, 0.02, 0.05), vel_noise=(0.01, 0.03))
    sim = BatchSimulator(4000, randomization=rand, noise_method=method)
    assert sim.noise_method == method
    sim.reset(POSE0, seed=1)
    pose, vel = sim.measure()
    np.testing.assert_array_equal(pose, sim.measure()[0])
    err = pose - sim.pose
    np.testing.assert_allclose(err.std(axis=(0, 1)), [0.02, 0.02, 0.05], rtol=0.05)
    np.testing.assert_allclose(vel.std(axis=(0, 1)), [0.01, 0.03], rtol=0.05)
    assert np.abs(err.mean(axis=(0, 1))).max() < 0.003


def test_time_counts_steps_without_drift():
    sim = BatchSimulator(1)
    sim.reset(POSE0, seed=0)
    for _ in range(600):
        sim.step(np.zeros((1, 3, 2)))
    assert sim.t[0] == 60.0


@pytest.mark.parametrize(
    "v_ref, match",
    [(np.zeros((2, 3, 2)), "shape \\(1, 3, 2\\)"), (np.zeros((1, 3)), "shape"),
     (np.full((1, 3, 2), np.nan), "NaN"), (np.full((1, 3, 2), np.inf), "inf")],
)
def test_bad_step_input_raises(v_ref, match):
    sim = BatchSimulator(1)
    sim.reset(POSE0, seed=0)
    with pytest.raises(InputError, match=match):
        sim.step(v_ref)


def test_bad_construction_and_reset_raise():
    with pytest.raises(ConfigError, match="num_formations"):
        BatchSimulator(0)
    with pytest.raises(ConfigError, match="dt"):
        BatchSimulator(1, dt=-0.1)
    with pytest.raises(ConfigError, match="substeps"):
        BatchSimulator(1, substeps=0)
    with pytest.raises(ConfigError, match="theta_scale"):
        Randomization(theta_scale=1.5)
    with pytest.raises(ConfigError, match="pose_noise"):
        Randomization(pose_noise=(0.1, 0.1))
    sim = BatchSimulator(2)
    with pytest.raises(RuntimeError, match="reset"):
        sim.step(np.zeros((2, 3, 2)))
    with pytest.raises(InputError, match="initial_pose"):
        sim.reset(np.zeros((3, 2)))
    with pytest.raises(InputError, match="indices"):
        sim.reset(POSE0, indices=[5])
    with pytest.raises(InputError, match="seed"):
        sim.reset(POSE0, seed=[1, 2, 3])
