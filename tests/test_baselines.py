"""The paper's layers, each alone against closed-form truth, then the stacked controller."""

import json
import subprocess
import sys

import numpy as np
import pytest

from baselines.metrics import performance_indexes
from formation_env import BatchSimulator, ConfigError, InputError, RobotParams, geometry
from formation_env.compensation.compensators import (
    AdaptiveCompensation,
    CompensatorGains,
    FixedCompensation,
    NoCompensation,
    regressor,
)
from formation_env.control.law import FormationController, formation_error, robot_velocities
from formation_env.control.multilayer import VelocityDifferentiator
from formation_env.robot.params import ActuatorLimits, preset_theta

THETA = preset_theta("pioneer3dx_laser")


def test_eq6_output_and_psi_wrap():
    ctrl = FormationController(kappa=(1, 2, 3, 4, 5, 6))
    q = np.array([[0, 0, np.pi - 0.1, 1, 1, 1]])
    q_des = np.array([[1, 1, -np.pi + 0.1, 1.5, 1, 1]])
    out = ctrl(q, q_des, np.full((1, 6), 0.5))
    np.testing.assert_allclose(out, [[1.5, 2.5, 0.5 + 3 * 0.2, 0.5 + 4 * 0.5, 0.5, 0.5]])
    sat = FormationController(kappa=(1,) * 6, saturation=(0.1,) * 6)
    assert np.abs(sat(q, q_des, np.zeros((1, 6)))).max() == pytest.approx(0.1)


def test_bad_gains_raise():
    with pytest.raises(ConfigError, match="kappa"):
        FormationController(kappa=(1, 1, 1, 1, 1, 0))
    with pytest.raises(ConfigError, match="k_u"):
        CompensatorGains(k_u=-1)
    with pytest.raises(ConfigError, match="gamma"):
        AdaptiveCompensation(THETA, gamma=(1, 1, 1, 1, 1, -1))
    with pytest.raises(ConfigError, match="theta1 and theta2"):
        FixedCompensation(np.zeros(6))


def test_perfect_velocity_tracking_gives_eq7_decay_at_rate_kappa():
    """Robots that follow v_d exactly (kinematics of eq. 1 only): q_err(t) = exp(-kappa t) q_err(0)."""
    kappa = np.array([0.5, 0.8, 1.0, 1.2, 0.7, 0.9])
    ctrl = FormationController(tuple(kappa))
    q_des = np.array([[0.0, 0.0, 0.3, 1.0, 1.2, 1.0]])
    q0 = q_des + np.array([[0.2, -0.1, 0.1, 0.1, -0.1, 0.15]])
    h = geometry.inverse(q0).reshape(1, 3, 2)
    psi = np.array([[0.4, -1.0, 2.0]])
    a = np.full(3, 0.2)
    dt, steps = 1e-3, 2000
    for _ in range(steps):  # midpoint rule on eq. 1 driven by v_d
        def rates(h, psi):
            q = geometry.forward(h.reshape(1, 6))
            v = robot_velocities(q, ctrl(q, q_des, np.zeros((1, 6))), psi, a)
            c, s = np.cos(psi), np.sin(psi)
            hd = np.stack([c * v[..., 0] - a * s * v[..., 1], s * v[..., 0] + a * c * v[..., 1]], -1)
            return hd, v[..., 1]
        k1 = rates(h, psi)
        k2 = rates(h + 0.5 * dt * k1[0], psi + 0.5 * dt * k1[1])
        h, psi = h + dt * k2[0], psi + dt * k2[1]
    err = formation_error(q_des, geometry.forward(h.reshape(1, 6)))[0]
    np.testing.assert_allclose(err, np.exp(-kappa * dt * steps) * (q_des - q0)[0], rtol=1e-4, atol=1e-7)


def test_eq9_equals_its_matrix_form():
    rng = np.random.default_rng(0)
    gains = CompensatorGains(3.0, 5.0, 0.7, 1.3)
    v_d, v_d_dot, v = rng.normal(size=(3, 4, 3, 2))
    th = np.abs(rng.normal(size=(4, 3, 6))) + 0.1
    G = regressor(v_d, v_d_dot, v, gains)
    got = np.einsum("nrij,nrj->nri", G, th)
    for n in range(4):
        for r in range(3):
            t1, t2, t3, t4, t5, t6 = th[n, r]
            (_u_d, _w_d), (u, w) = v_d[n, r], v[n, r]
            H = np.diag([t1, t2])
            C = np.array([[0, -t3 * w], [t3 * w, 0]])
            F = np.array([[t4, 0], [0, t6 + (t5 - t3) * u]])
            T = gains.saturated_error(v_d[n, r] - v[n, r])
            want = H @ (v_d_dot[n, r] + T) + C @ v_d[n, r] + F @ v_d[n, r]
            np.testing.assert_allclose(got[n, r], want, rtol=1e-12)
    assert np.all(np.abs(gains.saturated_error(np.full(2, 1e6))) <= [0.7, 1.3])


def velocity_tracking(comp, steps=1200, seed=0, theta_scale=0.0):
    """Drive each robot with a smooth v_d(t); return |v_err| per step (N, steps)."""
    sim = BatchSimulator(8, RobotParams(THETA, limits=ActuatorLimits.none()))
    rng = np.random.default_rng(seed)
    sim.reset(np.zeros((3, 3)), seed=seed)
    comp.reset(8)
    freq = rng.uniform(0.05, 0.5, (8, 3, 2))
    amp = np.array([0.25, 0.6]) * rng.uniform(0.5, 1.0, (8, 3, 2))
    errs = []
    for k in range(steps):
        t = k * sim.dt
        v_d = np.array([0.35, 0.0]) + amp * np.sin(freq * t)
        v_d_dot = amp * freq * np.cos(freq * t)
        _, v = sim.measure()
        sim.step(comp(v_d, v_d_dot, v, sim.dt))
        errs.append(np.linalg.norm(v_d - v, axis=-1).mean(-1))
    return np.array(errs).T, comp


def test_fixed_compensation_with_exact_estimates_tracks_v_d():
    exact, _ = velocity_tracking(FixedCompensation(THETA))
    none, _ = velocity_tracking(NoCompensation())
    assert exact[:, 100:].mean() < 0.2 * none[:, 100:].mean()
    assert exact[:, 100:].max() < 0.02


def test_adaptive_estimates_stay_bounded_and_beat_fixed_wrong_estimates():
    wrong = 0.6 * THETA
    fixed, _ = velocity_tracking(FixedCompensation(wrong), steps=6000)
    adapt, comp = velocity_tracking(AdaptiveCompensation(wrong), steps=6000)  # 10 minutes
    assert adapt[:, -1000:].mean() < 0.5 * fixed[:, -1000:].mean()
    th = comp.theta_hat
    assert np.all(np.isfinite(th))
    assert np.all(th[..., [0, 1, 3, 5]] > 0) and np.abs(th).max() < 5 * np.abs(THETA).max()


def test_adaptive_step_is_the_documented_discretisation_of_eq10():
    """One call against the module docstring's formulas written out in numpy: v_ref = G th,
    th+ = clip((th + Ts gamma G^T e / n) / (1 + Ts gamma Gamma)), n = 1 + Ts sum gamma ||G_j||^2."""
    rng = np.random.default_rng(4)
    theta0 = THETA * rng.uniform(0.5, 1.5, (2, 3, 6))
    comp = AdaptiveCompensation(theta0)
    comp.reset(2)
    v_d, v_d_dot, v = rng.normal(0, 0.5, (3, 2, 3, 2))
    dt = 0.1
    G = regressor(v_d, v_d_dot, v, comp.gains)
    want_ref = np.einsum("nrij,nrj->nri", G, theta0)
    grad = np.einsum("nrij,nri->nrj", G, v_d - v)
    norm = 1.0 + dt * np.einsum("j,nrij->nr", comp.gamma, G * G)[..., None]
    th = (theta0 + dt * comp.gamma * grad / norm) / (1.0 + dt * comp.gamma * comp.Gamma)
    mag = np.abs(theta0)
    signed = np.isin(np.arange(6), [2, 4])
    lo = np.where(signed, -4 * np.maximum(mag, 0.05), np.maximum(mag / 4, comp.floor))
    hi = np.where(signed, 4 * np.maximum(mag, 0.05), 4 * mag)
    got_ref = comp(v_d, v_d_dot, v, dt)
    np.testing.assert_allclose(got_ref, want_ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(comp.theta_hat, np.clip(th, lo, hi), rtol=1e-13, atol=1e-15)


def test_adaptation_survives_huge_regressors():
    """Shape steps make v_d_dot impulsive: a plain Euler step of eq. 10 diverges there."""
    comp = AdaptiveCompensation(THETA)
    comp.reset(1)
    rng = np.random.default_rng(1)
    for _ in range(2000):
        v_d, v = rng.normal(0, 2, (2, 1, 3, 2))
        comp(v_d, rng.normal(0, 50, (1, 3, 2)), v, 0.1)
    assert np.all(np.isfinite(comp.theta_hat)) and np.abs(comp.theta_hat).max() < 100
    assert np.all(comp.theta_hat[..., [0, 1, 3, 5]] >= 1e-3)


def test_compensator_input_shapes_are_checked():
    comp = FixedCompensation(THETA)
    comp.reset(2)
    with pytest.raises(InputError, match="v_d must have shape \\(2, 3, 2\\)"):
        comp(np.zeros((1, 3, 2)), np.zeros((2, 3, 2)), np.zeros((2, 3, 2)), 0.1)


def test_differentiator_is_a_clipped_backward_difference():
    d = VelocityDifferentiator(0.1, clip=(0.3, 1.0))
    np.testing.assert_array_equal(d(np.ones((1, 3, 2))), 0.0)  # first call after reset
    out = d(np.ones((1, 3, 2)) + np.array([0.01, 1.0]))
    np.testing.assert_allclose(out[0, 0], [0.1, 1.0])


def test_metrics_on_known_inputs():
    t = np.arange(11) * 0.1
    err = np.zeros((11, 6))
    err[:, 0], err[:, 1] = 3.0, 4.0  # ||e_P|| = 5
    err[:, 3] = -2.0
    m = performance_indexes(t, err, 0.1)
    assert m["IAE_P"] == pytest.approx(5.5) and m["IAE_S"] == pytest.approx(2.2)
    assert m["ITAE_P"] == pytest.approx(0.1 * 5 * t.sum())
    assert performance_indexes(t, err, 0.1, "abs")["IAE_P"] == pytest.approx(7.7)
    with pytest.raises(ConfigError, match="unknown metric"):
        performance_indexes(t, err, 0.1, "rms")


def test_reproduce_cli_json_and_figures(tmp_path):
    from baselines.reproduce import main

    out = tmp_path / "r.json"
    assert main(["--json", str(out), "--out", str(tmp_path)]) == 0
    data = json.loads(out.read_text())
    assert set(data) == {"none", "fixed", "adaptive", "paper", "settings"}
    for m in ("none", "fixed", "adaptive", "paper"):
        keys = data[m] if m != "paper" else data[m]["none"]
        assert set(keys) == {"IAE_P", "IAE_S", "ITAE_P", "ITAE_S"}
    # what the reproduction does show: adaptation recovers most of the wrong estimates' loss
    assert data["adaptive"]["IAE_P"] < 0.5 * data["fixed"]["IAE_P"]
    assert len(list(tmp_path.glob("fig3*.png"))) == 6


def test_import_formation_env_pulls_neither_torch_nor_baselines():
    code = "import sys, formation_env; print(sorted(m for m in ('torch', 'baselines', 'agents', \
'stable_baselines3', 'numba', 'matplotlib', 'pettingzoo') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    code = "import sys, baselines.reproduce; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_cli_lists_commands_and_rejects_unknown_ones(capsys):
    from agents.cli import main

    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert all(c in out for c in ("reproduce", "train", "evaluate", "benchmark"))
    assert main(["fly"]) == 2
    assert "unknown command 'fly'" in capsys.readouterr().err
