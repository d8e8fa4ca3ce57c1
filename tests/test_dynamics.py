"""Robot layer: closed-form steady states of eq. 8, the circle of eq. 1, RK4's order,
actuator limits, and parameter validation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formation_env import ConfigError, InputError
from formation_env.robot.dynamics import coefficients, rk4_step
from formation_env.robot.params import PRESETS, ActuatorLimits, RobotParams, preset_theta
from formation_env.sim.simulator import BatchSimulator

NO_LIMITS = ActuatorLimits.none()


def run(sim, v_ref, steps):
    for _ in range(steps):
        sim.step(v_ref)
    return sim


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_constant_u_ref_settles_at_u_ref_over_theta4(name):
    sim = BatchSimulator(1, RobotParams.from_presets(name, limits=NO_LIMITS))
    sim.reset(np.zeros((3, 3)), seed=0)
    tau = max(preset_theta(name)[0] / preset_theta(name)[3], 0.05)
    run(sim, np.tile([0.4, 0.0], (1, 3, 1)), int(40 * tau / sim.dt) + 10)
    np.testing.assert_allclose(sim.velocity[0, :, 0], 0.4 / preset_theta(name)[3], rtol=1e-9)
    np.testing.assert_allclose(sim.velocity[0, :, 1], 0.0, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.sampled_from(sorted(PRESETS)), st.floats(-0.6, 0.6), st.floats(-1.2, 1.2))
def test_steady_state_of_eq8_in_closed_form(name, u_star, w_star):
    # at rest dv/dt = 0: u_ref = th4 u - th3 w^2 and w_ref = (th6 + th5 u) w (eq. 8)
    th = preset_theta(name)
    if th[5] + th[4] * u_star <= 0.2:
        return  # outside property 3 of the paper (F not positive definite)
    v_ref = np.tile([th[3] * u_star - th[2] * w_star**2, (th[5] + th[4] * u_star) * w_star], (1, 3, 1))
    sim = BatchSimulator(1, RobotParams.from_presets(name, limits=NO_LIMITS))
    sim.reset(np.zeros((3, 3)), seed=0)
    slow = max(th[0] / th[3], th[1] / (th[5] + th[4] * u_star))
    run(sim, v_ref, int(60 * slow / sim.dt) + 20)
    np.testing.assert_allclose(sim.velocity[0], np.tile([u_star, w_star], (3, 1)), atol=1e-7)


def test_point_of_interest_follows_the_closed_form_circle():
    th = preset_theta("pioneer3dx_laser")
    u, w, a, psi0 = 0.3, 0.5, 0.2, 0.7
    v_ref = np.tile([th[3] * u - th[2] * w**2, (th[5] + th[4] * u) * w], (1, 3, 1))
    sim = BatchSimulator(1, RobotParams(theta=th, a=a, limits=NO_LIMITS), substeps=4)
    sim.reset(np.tile([1.0, 2.0, psi0], (3, 1)), seed=0, initial_velocity=np.tile([u, w], (3, 1)))
    run(sim, v_ref, 100)
    t = 10.0
    cx0, cy0 = 1.0 - a * np.cos(psi0), 2.0 - a * np.sin(psi0)  # wheel-axle centre
    psi = psi0 + w * t
    cx = cx0 + u / w * (np.sin(psi) - np.sin(psi0))
    cy = cy0 - u / w * (np.cos(psi) - np.cos(psi0))
    expected = [cx + a * np.cos(psi), cy + a * np.sin(psi), np.angle(np.exp(1j * psi))]
    np.testing.assert_allclose(sim.pose[0, 0], expected, atol=1e-8)


def test_rk4_is_fourth_order():
    th = np.array([0.26, 0.25, -0.05, 0.99, 0.1, 1.07])
    coef = coefficients(np.tile(th, (1, 3, 1)))
    s0 = np.stack([np.full((1, 3), v) for v in (0.0, 0.0, 0.3, 0.1, -0.4)])
    v_ref, delta = np.tile([0.6, 0.9], (1, 3, 1)), np.zeros((1, 3, 2))

    def solve(sub):
        s = s0.copy()
        rk4_step(s, v_ref, np.full((1, 3, 2), np.inf), delta, coef, np.full((1, 3), 0.2), 2.0, sub,
                 np.full(4, np.inf))
        return s

    exact = solve(4096)
    errs = [np.abs(solve(n) - exact).max() for n in (16, 32, 64)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.8) & (orders < 4.3)), orders


def test_actuator_limits_hold():
    lim = ActuatorLimits()
    sim = BatchSimulator(1, RobotParams(limits=lim))
    sim.reset(np.zeros((3, 3)), seed=0)
    prev = sim.velocity
    for k in range(200):
        sim.step(np.tile([5.0 if k < 120 else -5.0, 8.0 * np.sin(k / 5)], (1, 3, 1)))
        vel = sim.velocity
        dv = np.abs(vel - prev) / sim.dt
        assert np.all(dv[..., 0] <= lim.du_max + 1e-9) and np.all(dv[..., 1] <= lim.dw_max + 1e-9)
        assert np.all(np.abs(vel[..., 0]) <= lim.u_max) and np.all(np.abs(vel[..., 1]) <= lim.w_max)
        prev = vel
    assert np.isclose(np.abs(sim.velocity[..., 0]).max(), lim.u_max) or k < 150


def test_heterogeneous_formation_uses_each_robots_theta():
    robot = RobotParams.from_presets(("pioneer3dx_laser", "pioneer3dx", "robulab10"), limits=NO_LIMITS)
    sim = BatchSimulator(1, robot)
    sim.reset(np.zeros((3, 3)), seed=0)
    run(sim, np.tile([0.3, 0.0], (1, 3, 1)), 400)
    np.testing.assert_allclose(sim.velocity[0, :, 0], 0.3 / robot.theta[:, 3], rtol=1e-9)


def test_delta_shifts_the_steady_state():
    sim = BatchSimulator(1, RobotParams(limits=NO_LIMITS))
    sim.reset(np.zeros((3, 3)), seed=0, delta=np.tile([0.1, 0.0], (3, 1)))
    run(sim, np.tile([0.4, 0.0], (1, 3, 1)), 300)
    np.testing.assert_allclose(sim.velocity[0, :, 0], 0.3 / sim.theta[0, :, 3], rtol=1e-9)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"a": 0.0}, "a \\(point-of-interest offset\\) must be > 0"),
        ({"a": [0.2, -0.1, 0.2]}, "must be > 0"),
        ({"theta": [0.0, 0.25, 0, 1, 0, 1]}, "theta1 and theta2"),
        ({"theta": [0.26, -0.1, 0, 1, 0, 1]}, "theta1 and theta2"),
        ({"theta": [0.26, np.nan, 0, 1, 0, 1]}, "NaN"),
        ({"theta": np.ones((2, 6))}, "shape"),
    ],
)
def test_bad_robot_params_raise(kwargs, match):
    with pytest.raises((ConfigError, InputError), match=match):
        RobotParams(**kwargs)


def test_unknown_preset_lists_known_ones():
    with pytest.raises(ConfigError, match="unknown robot preset 'pioneer9'.*pioneer3dx"):
        RobotParams.from_presets("pioneer9")


def test_bad_limits_raise():
    with pytest.raises(ConfigError, match="u_max"):
        ActuatorLimits(u_max=-1)
    with pytest.raises(ConfigError, match="dw_max"):
        ActuatorLimits(dw_max=float("nan"))


def test_servo_accepts_references_up_to_the_ones_holding_top_speed():
    # RobuLAB-10: th4 = 6.48, so holding 0.5 m/s takes u_ref = 3.24 (> u_max): accepted
    robot = RobotParams.from_presets("robulab10")
    np.testing.assert_allclose(robot.ref_max[:, 0], 0.75 * 6.48)
    sim = BatchSimulator(1, robot)
    sim.reset(np.zeros((3, 3)), seed=0)
    run(sim, np.tile([6.48 * 0.5, 0.0], (1, 3, 1)), 600)
    np.testing.assert_allclose(sim.velocity[0, :, 0], 0.5, rtol=1e-6)
    # Pioneer: a 5 m/s reference is clipped to u_max th4, which settles at u_max exactly
    sim = BatchSimulator(1, RobotParams())
    sim.reset(np.zeros((3, 3)), seed=0)
    run(sim, np.tile([5.0, 0.0], (1, 3, 1)), 200)
    np.testing.assert_allclose(sim.velocity[0, :, 0], 0.75, rtol=1e-6)
