"""The robot count R is the data's wherever the code is not the paper's triangle: robot
parameters, the simulator, the differentiator and the compensators work for any R >= 1,
and, each robot's dynamics and compensation being independent of the others', a robot's
numbers do not depend on how many robots share its formation."""

import numpy as np
import pytest

from formation_env import BatchSimulator, ConfigError, InputError, Randomization, RobotParams
from formation_env.compensation.compensators import (
    AdaptiveCompensation,
    FixedCompensation,
    regressor,
)
from formation_env.control.multilayer import VelocityDifferentiator
from formation_env.robot.params import PRESETS, ActuatorLimits, preset_theta

NAMES = ("pioneer3dx_laser", "pioneer2", "khepera3", "pioneer3dx", "wheelchair_55kg")
A = np.array([0.2, 0.15, 0.05, 0.25, 0.3])


def inputs(k, n, robots):
    """A deterministic input per step k, formation and robot (robot i's depends on i only)."""
    f = np.arange(n)[:, None]
    i = np.arange(robots)[None, :]
    u = 0.3 + 0.2 * np.sin(0.1 * k + f + 0.7 * i)
    w = 0.9 * np.cos(0.07 * k + 2 * f - 1.3 * i)
    return np.stack([u, w], -1)


def initial(n, robots):
    i = np.arange(robots)
    pose = np.stack([np.broadcast_to(np.cos(i), (n, robots)) + np.arange(n)[:, None],
                     np.broadcast_to(np.sin(2 * i), (n, robots)),
                     np.broadcast_to(0.4 * i - 1.0, (n, robots))], -1)
    vel = np.stack([np.broadcast_to(0.1 * i, (n, robots)), np.broadcast_to(0.2 - 0.1 * i, (n, robots))], -1)
    return pose, vel


# ------------------------------------------------------------------ RobotParams
def test_robot_params_count_from_the_presets():
    five = RobotParams.from_presets(NAMES, a=A)
    assert five.num_robots == 5
    np.testing.assert_array_equal(five.theta, np.stack([preset_theta(n) for n in NAMES]))
    np.testing.assert_array_equal(five.a, A)
    assert five.ref_max.shape == (5, 2)
    assert RobotParams.from_presets(("khepera3",)).num_robots == 1
    assert RobotParams.from_presets("pioneer2", num_robots=2).theta.shape == (2, 6)


def test_robot_params_default_is_the_triangle_unchanged():
    default, named = RobotParams(), RobotParams.from_presets("pioneer3dx_laser")
    assert default.num_robots == named.num_robots == 3
    np.testing.assert_array_equal(default.theta, np.tile(PRESETS["pioneer3dx_laser"], (3, 1)))
    np.testing.assert_array_equal(default.a, [0.2, 0.2, 0.2])
    np.testing.assert_array_equal(named.theta, default.theta)
    assert RobotParams(theta=preset_theta("pioneer2")).num_robots == 3


def test_robot_params_any_count_from_theta_or_a():
    assert RobotParams(theta=np.tile(preset_theta("pioneer2"), (4, 1)), a=0.1).num_robots == 4
    shared = RobotParams(theta=preset_theta("pioneer2"), a=[0.1, 0.2, 0.3, 0.4, 0.5])
    assert shared.num_robots == 5
    np.testing.assert_array_equal(shared.theta, np.tile(preset_theta("pioneer2"), (5, 1)))


@pytest.mark.parametrize("make, match", [
    (lambda: RobotParams.from_presets(()), "preset name"),
    (lambda: RobotParams.from_presets(NAMES, num_robots=3), "preset name"),
    (lambda: RobotParams.from_presets("pioneer2", num_robots=0), "num_robots"),
    (lambda: RobotParams(theta=np.ones((0, 6))), "shape"),
    (lambda: RobotParams(theta=np.ones((2, 5)), a=0.2), "shape"),
    (lambda: RobotParams(theta=np.ones((4, 6)), a=[0.2, 0.2]), "shape \\(4,\\)"),
])
def test_robot_params_bad_counts_raise(make, match):
    with pytest.raises(ConfigError, match=match):
        make()


# ------------------------------------------------------------------ simulator
@pytest.mark.parametrize("robots", [1, 2, 5])
@pytest.mark.parametrize("limits", [ActuatorLimits(), ActuatorLimits.none()])
def test_each_robot_of_r_robots_moves_as_it_would_alone(robots, limits):
    """Independent truth: a robot's dynamics do not involve the others', so robot i of an
    R-robot simulator equals a one-robot simulator with its theta, a and inputs, bit for bit."""
    n, steps = 3, 30
    robot = RobotParams.from_presets(NAMES[:robots], a=A[:robots], limits=limits)
    assert robot.num_robots == robots
    sim = BatchSimulator(n, robot, substeps=3)
    assert sim.num_robots == robots
    pose, vel = initial(n, robots)
    sim.reset(pose, seed=5, initial_velocity=vel)
    alone = []
    for i in range(robots):
        s = BatchSimulator(n, RobotParams.from_presets((NAMES[i],), a=A[i], limits=limits), substeps=3)
        s.reset(pose[:, i:i + 1], seed=5, initial_velocity=vel[:, i:i + 1])
        alone.append(s)
    for k in range(steps):
        v_ref = inputs(k, n, robots)
        sim.step(v_ref)
        for i, s in enumerate(alone):
            s.step(v_ref[:, i:i + 1])
    assert sim.pose.shape == (n, robots, 3) and sim.velocity.shape == (n, robots, 2)
    assert sim.positions.shape == (n, 2 * robots)
    for i, s in enumerate(alone):
        np.testing.assert_array_equal(sim.pose[:, i:i + 1], s.pose)
        np.testing.assert_array_equal(sim.velocity[:, i:i + 1], s.velocity)
    assert np.linalg.norm(sim.pose[..., :2] - pose[..., :2], axis=-1).min() > 0.2  # they did move
    np.testing.assert_array_equal(sim.positions.reshape(n, robots, 2), sim.pose[..., :2])


def test_five_robots_share_the_triangles_robots_numbers():
    """The default triangle and a 5-robot formation with the same first three robots: those
    three move alike (the R = 3 code path is the R-generic one)."""
    n = 2
    sim3 = BatchSimulator(n)
    sim5 = BatchSimulator(n, RobotParams.from_presets("pioneer3dx_laser", num_robots=5))
    pose, vel = initial(n, 5)
    sim3.reset(pose[:, :3], seed=1, initial_velocity=vel[:, :3])
    sim5.reset(pose, seed=1, initial_velocity=vel)
    for k in range(20):
        v_ref = inputs(k, n, 5)
        sim3.step(v_ref[:, :3])
        sim5.step(v_ref)
    np.testing.assert_array_equal(sim5.pose[:, :3], sim3.pose)
    np.testing.assert_array_equal(sim5.velocity[:, :3], sim3.velocity)


def test_randomised_start_draws_per_robot():
    """Theta factors are uniforms of lanes 6 i + k: robot i's factors are the same whatever
    R (the hash's lanes are independent of how many are drawn); a payload event scales every
    robot's th1, th2, th3, th5 by the formation's factor; shapes follow R."""
    rand = Randomization(theta_scale=0.3)
    sims = {r: BatchSimulator(4, RobotParams.from_presets(NAMES[:r], a=A[:r]), randomization=rand)
            for r in (3, 5)}
    for r, sim in sims.items():
        sim.reset(initial(4, r)[0], seed=9)
    np.testing.assert_array_equal(sims[5].theta[:, :3], sims[3].theta)
    factors = sims[5].theta / np.stack([preset_theta(n) for n in NAMES])
    assert np.all(np.abs(factors - 1) <= 0.3) and np.unique(factors).size == factors.size

    event = Randomization(payload_prob=1.0, payload_time=(0.15, 0.25), payload_scale=(1.3, 1.6),
                          pose_noise=(0.01, 0.01, 0.01), vel_noise=(0.01, 0.01))
    sim = BatchSimulator(3, RobotParams.from_presets(NAMES, a=A), randomization=event)
    sim.reset(initial(3, 5)[0], seed=2)
    for k in range(4):
        sim.step(inputs(k, 3, 5))
    ratio = sim.theta / np.stack([preset_theta(n) for n in NAMES])
    scaled = np.zeros(6, bool)
    scaled[[0, 1, 2, 4]] = True
    np.testing.assert_allclose(ratio[..., ~scaled], 1.0, rtol=0, atol=0)
    factor = ratio[:, 0, 0]
    assert np.all((factor >= 1.3) & (factor <= 1.6))
    np.testing.assert_allclose(ratio[..., scaled], np.broadcast_to(factor[:, None, None], (3, 5, 4)),
                               rtol=1e-15)
    pose, vel = sim.measure()
    assert pose.shape == (3, 5, 3) and vel.shape == (3, 5, 2)
    assert sim.measurement_noise().shape == (3, 5, 5)
    assert 0 < np.abs(pose - sim.pose).max() < 0.1


def test_simulator_shapes_are_checked_against_r():
    sim = BatchSimulator(2, RobotParams.from_presets("pioneer2", num_robots=4))
    with pytest.raises(InputError, match="initial_pose"):
        sim.reset(np.zeros((3, 3)), seed=0)
    sim.reset(np.zeros((4, 3)), seed=0)
    with pytest.raises(InputError, match="v_ref must have shape \\(2, 4, 2\\)"):
        sim.step(np.zeros((2, 3, 2)))
    sim.step(np.zeros((2, 4, 2)))
    assert sim.pose.shape == (2, 4, 3) and sim.theta.shape == (2, 4, 6)


# ------------------------------------------------------------------ differentiator
def test_differentiator_is_per_robot_for_any_r():
    clip = (0.3, 1.0)
    v = [inputs(k, 3, 5) * (1 + k % 3) for k in range(6)]
    d5, d3, d1 = (VelocityDifferentiator(0.1, clip) for _ in range(3))
    d5.reset(3, num_robots=5)
    d3.reset(3)
    for vk in v:
        r5, r3, r1 = d5(vk), d3(vk[:, :3]), d1(vk[:, 4:])
        assert r5.shape == (3, 5, 2)
        np.testing.assert_array_equal(r5[:, :3], r3)
        np.testing.assert_array_equal(r5[:, 4:], r1)
    assert np.abs(r5).max() > 0 and np.all(np.abs(r5) <= np.array(clip))
    d5.reset(3, indices=np.array([1]))  # a partial reset keeps R
    assert d5.previous.shape == (3, 5, 2) and np.isnan(d5.previous[1]).all()
    np.testing.assert_array_equal(d5(v[0])[1], 0.0)


# ------------------------------------------------------------------ compensators
@pytest.mark.parametrize("cls", [FixedCompensation, AdaptiveCompensation])
def test_compensators_are_per_robot_for_any_r(cls):
    """Eqs. 9-10 are per robot: an R = 5 compensator equals, on the robots they share, the
    R = 3 one on robots 0-2 and the R = 2 one on robots 3-4 (estimates included)."""
    theta = 1.4 * np.stack([preset_theta(n) for n in NAMES])
    n = 4
    c5, c3, c2 = cls(theta), cls(theta[:3]), cls(theta[3:])
    for c, r in ((c5, 5), (c3, 3), (c2, 2)):
        c.reset(n)
        assert c.num_robots == r and c.theta_hat.shape == (n, r, 6)
    for k in range(25):
        v_d, v_d_dot = inputs(k, n, 5), 0.3 * inputs(k + 7, n, 5)
        v = 0.8 * inputs(k - 2, n, 5)
        out5 = c5(v_d, v_d_dot, v, 0.1)
        out3 = c3(v_d[:, :3], v_d_dot[:, :3], v[:, :3], 0.1)
        out2 = c2(v_d[:, 3:], v_d_dot[:, 3:], v[:, 3:], 0.1)
        np.testing.assert_array_equal(out5, np.concatenate([out3, out2], axis=1))
    np.testing.assert_array_equal(c5.theta_hat, np.concatenate([c3.theta_hat, c2.theta_hat], axis=1))
    if cls is AdaptiveCompensation:
        assert not np.array_equal(c5.theta_hat[0], theta)  # it adapted
    with pytest.raises(InputError, match="v_d must have shape \\(4, 5, 2\\)"):
        c5(v_d[:, :3], v_d_dot, v, 0.1)


def test_compensator_robot_count_for_a_shared_row():
    th = preset_theta("pioneer2")
    assert FixedCompensation(th).num_robots == 3  # the paper's triangle by default
    c = AdaptiveCompensation(th, num_robots=5)
    c.reset(2)
    assert c.theta_hat.shape == (2, 5, 6)
    np.testing.assert_array_equal(c.theta_hat, np.broadcast_to(th, (2, 5, 6)))
    with pytest.raises(ConfigError, match="num_robots"):
        FixedCompensation(np.tile(th, (2, 1)), num_robots=3)


def test_regressor_is_per_robot_for_any_r():
    from formation_env.compensation.compensators import CompensatorGains

    g = CompensatorGains()
    v_d, v_d_dot, v = inputs(1, 2, 5), inputs(2, 2, 5), inputs(3, 2, 5)
    G5 = regressor(v_d, v_d_dot, v, g)
    assert G5.shape == (2, 5, 2, 6)
    np.testing.assert_array_equal(G5[:, :3], regressor(v_d[:, :3], v_d_dot[:, :3], v[:, :3], g))
    np.testing.assert_array_equal(G5[:, 3:], regressor(v_d[:, 3:], v_d_dot[:, 3:], v[:, 3:], g))
    np.testing.assert_array_equal(G5[1, 4], regressor(v_d[1, 4:], v_d_dot[1, 4:], v[1, 4:], g)[0])
