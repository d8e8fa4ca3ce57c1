"""The environment step as one compiled call (see :class:`formation_env.envs.core.FormationCore`).

A step of N formations is: map the normalised actions to v_ref, integrate the robots
(:func:`formation_env.robot.kernels.rk4_inplace`), then for each formation measure, run the
planning layer, K, and (compensation / residual action layers) the control layer, J^-1,
eq. 2, the v_d difference and the baseline compensator, and write observation, reward,
termination and the running indexes. Every equation is the one compiled function that the
numpy APIs use too (:mod:`formation_env.geometry.kernels`, :mod:`formation_env.planning.kernels`,
:mod:`formation_env.control.kernels`); this module only wires them and holds the RL-specific parts
(observation layout, reward). Done in Python, the same step made ~60 small numpy calls
per step: ~300 us at N = 1.

``formation_env.control.kernels`` is imported here (the env runs the baseline layers for the
compensation and residual action layers); this module is itself imported lazily by the core.
"""

from __future__ import annotations

import math

import numpy as np

from formation_env._jit import inline, jit
from formation_env.compensation.kernels import compensate, saturation
from formation_env.control.kernels import control_law, differentiate, formation_error, robot_velocities
from formation_env.envs.constants import RESIDUAL, VELOCITY
from formation_env.geometry.kernels import degenerate, forward_trig, inverse_cs, norm2, wrap
from formation_env.planning.kernels import path_pose, shape_point, table_point
from formation_env.robot.kernels import coefficients_row, rk4_range
from formation_env.sim.constants import PAYLOAD_THETA_INDICES as PAYLOAD_THETA
from formation_env.sim.constants import STREAM_NOISE
from formation_env.sim.kernels import box_muller_row, uniform_row, ziggurat_row

# layout of the float64 configuration vector ``cfg`` (built by FormationCore)
DT, W_POSE, W_SHAPE, W_VELOCITY, W_EFFORT, W_FAILURE = 0, 1, 2, 3, 4, 5
COLLISION, DIVERGENCE, MAX_CYCLES, LAYER, SUBSTEPS, OBS_CLIP = 6, 7, 8, 9, 10, 11
# observation scales are stored as their reciprocals (a multiply, not a divide, per entry)
RES_SCALE, INV_V_MAX, INV_ACC_SCALE = 12, 14, 16  # pairs [u, w]
INV_ERR_SCALE, INV_QDOT_SCALE = 18, 24  # six each
# sensor noise: HAS_NOISE (0: none, 1: Box-Muller, 2: ziggurat, rng.NOISE_METHODS' order
# + 1), then the five stds [x, y, psi, u, w] from NOISE_STD on
HAS_NOISE, NOISE_STD = 30, 31
CFG_SIZE = 36
NOISE_BOX_MULLER, NOISE_ZIGGURAT = 1, 2
#: normals of the sensor noise per formation (3 robots x [x, y, psi, u, w])
NOISE_LANES = 15

# error codes returned by the kernel
OK, PATH_STOPPED = 0, 2


@inline
def _put(obs, n, i, k, value, clip):  # pragma: no cover - compiled
    obs[n, i, k] = min(max(value, -clip), clip)


@jit(nogil=True)  # num_threads > 1 runs it on several threads at once
def env_step(stepping, active, action, cfg, state, trig, steps, ref_max, delta, coef, a, limits, episode,
             plan, ctrl, comp, buf, obs, reward, flags, stats, lo, hi):  # pragma: no cover - compiled
    """One env step (``stepping``) or the observation after a reset of the ``active`` formations,
    for formations lo..hi - 1 only (the others untouched).

    Compiled without the GIL: :class:`formation_env.envs.core.FormationCore` with num_threads > 1
    runs contiguous ranges in threads at once. Formations share nothing that is written
    (each one's noise, integration, layers and outputs are its own rows), so any split
    gives the same numbers as one call over all.

    Args:
        stepping: advance every formation by Ts first (else only observe ``active`` ones).
        active: (N,) bool, formations to observe when not stepping.
        action: (N, 3, 2) normalised actions (read when stepping).
        cfg: (CFG_SIZE,) configuration, see the layout constants.
        state, steps, ref_max, delta, coef, a, limits: the simulator's arrays (5, N, 3),
            (N,) int64 steps since reset, (N, 3, 2), (N, 3, 2), (N, 3, 6), (N, 3), (4,).
        trig: (2, N, 3) scratch: cos, sin of the headings from the integrator (saves three
            sincos per formation when the heading is measured without noise).
        episode: the simulator's per-formation bookkeeping (seed (N,) uint64, episode (N,)
            uint64, theta (N, 3, 6), payload_at (N,) int64, payload_factor (N,)). Stepping
            applies the payload events due (theta and coef of those formations, before the
            integration, as BatchSimulator.apply_events does); the sensor noise of a
            measured formation is drawn here, from its (seed, episode, step) on
            STREAM_NOISE, the numbers of ``BatchSimulator.measurement_noise`` to the bit
            (same compiled hash, Box-Muller or ziggurat), only for the formations
            measured and only if cfg[HAS_NOISE].
        plan: (offset, velocity, [amplitude, frequency, phase], times, shapes, transition,
            tables, index) (``PlanTable.arrays``): a tabulated formation (index[n, 0] >= 0)
            reads row min(steps, K) of its table (after its end the last row holds with
            zero rate), the others evaluate their path and shape schedule at steps Ts.
        ctrl: (kappa (6,), saturation (6,), v_d_dot clip (2,), prev v_d (N, 3, 2)).
        comp: (kind, theta^ (N, 3, 6), bounds (N, 2, 3, 6), adapt (12,), gains (4,)).
        buf: named (N, ...) signal buffers written here: pose (N, 3, 3), velocity (N, 3, 2),
            q, q_des, q_des_dot, q_err (N, 6), v_d, v_d_dot, v_err, v_ref_base, v_ref,
            prev_action (N, 3, 2).
        obs: (N, 3, D) float32 output; reward: (N, 3) output.
        flags: (N, 5) bool output [terminated, truncated, collision, diverged, degenerate].
        stats: (N, 7) running [IAE_P, IAE_S, ITAE_P, ITAE_S, SSE_P, SSE_S, effort].
        lo, hi: the formations this call handles.
    Returns:
        OK or PATH_STOPPED.
    """
    n_form = state.shape[1]
    lo, hi = max(lo, 0), min(hi, n_form)
    dt = cfg[DT]
    layer = int(cfg[LAYER])
    clip = cfg[OBS_CLIP]
    pose, vel, q, q_des, q_des_dot, q_err, v_d, v_d_dot, v_err, v_base, v_ref, prev_a = buf
    offset, velocity, terms, times, shapes, transition, table, index = plan
    amp, freq, phase = terms[0], terms[1], terms[2]
    kappa, sat, rate_clip, prev_vd = ctrl
    kind, theta, bounds, adapt, gains = comp
    seeds, episodes, true_theta, payload_at, payload_factor = episode
    if stepping:  # the caller has checked that every action is finite
        for n in range(lo, hi):
            if payload_at[n] == steps[n]:  # a payload event (-1: none): before integrating
                f = payload_factor[n]
                for i in range(3):
                    for j in PAYLOAD_THETA:
                        true_theta[n, i, j] *= f
                    coefficients_row(true_theta[n, i], coef[n, i])
            for i in range(3):
                for j in range(2):
                    u = min(max(action[n, i, j], -1.0), 1.0)
                    if layer == RESIDUAL:
                        r = v_base[n, i, j] + u * cfg[RES_SCALE + j]
                    else:
                        r = u * ref_max[n, i, j]
                    v_ref[n, i, j] = min(max(r, -ref_max[n, i, j]), ref_max[n, i, j])
                    prev_a[n, i, j] = u
        m = n_form * 3
        rk4_range(state.reshape(5, m), v_ref.reshape(m, 2), ref_max.reshape(m, 2),
                  delta.reshape(m, 2), coef.reshape(m, 6), a.reshape(m), dt, int(cfg[SUBSTEPS]), limits,
                  trig.reshape(2, m), 3 * lo, 3 * hi)
    code = OK
    noise_method = int(cfg[HAS_NOISE])
    uni = np.empty(2 * NOISE_LANES)
    z = np.zeros(NOISE_LANES)  # stays 0 without noise
    std = cfg[NOISE_STD:NOISE_STD + 5]
    stream = np.uint64(STREAM_NOISE)
    x = np.empty(6)
    cpsi = np.empty(3)
    spsi = np.empty(3)
    q_dot_ref = np.empty(6)
    for n in range(lo, hi):
        if stepping:
            steps[n] += 1
        elif not active[n]:
            continue
        # a non-finite state (an unstable loop without limits) is zeroed: the episode ends
        total = 0.0  # inf or NaN anywhere makes the sum non-finite
        for c in range(5):
            for i in range(3):
                total += state[c, n, i]
        finite = math.isfinite(total)
        if not finite:
            state[:, n, :] = 0.0
        # measurement (noise: z * std, lane 5 i + c, as measurement_noise's reshape)
        if noise_method == NOISE_BOX_MULLER:
            uniform_row(seeds[n], episodes[n], np.uint64(steps[n]), stream, uni)
            box_muller_row(uni, z)
        elif noise_method == NOISE_ZIGGURAT:
            ziggurat_row(seeds[n], episodes[n], np.uint64(steps[n]), stream, z)
        for i in range(3):
            for c in range(3):
                pose[n, i, c] = state[c, n, i] + z[5 * i + c] * std[c]
            e_psi = z[5 * i + 2] * std[2]
            if e_psi != 0.0:
                pose[n, i, 2] = wrap(pose[n, i, 2])
            vel[n, i, 0] = state[3, n, i] + z[5 * i + 3] * std[3]
            vel[n, i, 1] = state[4, n, i] + z[5 * i + 4] * std[4]
            x[2 * i], x[2 * i + 1] = pose[n, i, 0], pose[n, i, 1]
            if stepping and finite and e_psi == 0.0:
                cpsi[i], spsi[i] = trig[0, n, i], trig[1, n, i]
            else:
                cpsi[i], spsi[i] = math.cos(pose[n, i, 2]), math.sin(pose[n, i, 2])
        r = forward_trig(x[0], x[1], x[2], x[3], x[4], x[5])
        q[n, 0], q[n, 1], q[n, 2], q[n, 3], q[n, 4], q[n, 5] = r[:6]
        degen = degenerate(x[0], x[1], x[2], x[3], x[4], x[5])
        # planning layer at t = steps Ts (never drifts); a table reads row steps exactly
        t = steps[n] * dt
        if table.shape[0] != 0 and index[n, 0] >= 0:  # zero-size tables: only this size check
            ok = True
            c_des, s_des = table_point(table, index[n, 0], index[n, 1], float(steps[n]), q_des, q_des_dot, n)
        else:  # (branching here, not in an inline helper, is free: see table_point)
            ok, c_des, s_des = path_pose(offset, velocity, amp, freq, phase, n, t, q_des[n], q_des_dot[n])
            shape_point(times, shapes, transition, n, t, q_des[n], q_des_dot[n])
        if not ok:
            code = PATH_STOPPED
        formation_error(q_des[n], q[n], q_err[n])
        if layer != VELOCITY:  # control layer, conversion, compensation (the baseline's)
            control_law(q_err[n], q_des_dot[n], kappa, sat, q_dot_ref)
            robot_velocities(q[n], r[6:], q_dot_ref, cpsi, spsi, a[n], v_d[n])
            differentiate(v_d[n], prev_vd[n], dt, rate_clip, v_d_dot[n])
            for i in range(3):
                for j in range(2):
                    v_err[n, i, j] = v_d[n, i, j] - vel[n, i, j]
        # observation (layout: the PettingZoo env's docstring)
        xd = inverse_cs(q_des[n, 0], q_des[n, 1], c_des, s_des, q_des[n, 3], q_des[n, 4], q_des[n, 5])
        # path heading pi/2 - psiFd as (cos, sin) = (sin psiFd, cos psiFd)
        c_path, s_path = s_des, c_des
        for i in range(3):
            for j in range(6):
                _put(obs, n, i, j, q_err[n, j] * cfg[INV_ERR_SCALE + j], clip)
                _put(obs, n, i, 6 + j, q_des_dot[n, j] * cfg[INV_QDOT_SCALE + j], clip)
            dx, dy = xd[2 * i] - pose[n, i, 0], xd[2 * i + 1] - pose[n, i, 1]
            _put(obs, n, i, 12, cpsi[i] * dx + spsi[i] * dy, clip)  # own position error,
            _put(obs, n, i, 13, -spsi[i] * dx + cpsi[i] * dy, clip)  # robot frame
            # sin, cos of (path heading - own heading), by the difference formulas
            obs[n, i, 14] = s_path * cpsi[i] - c_path * spsi[i]
            obs[n, i, 15] = c_path * cpsi[i] + s_path * spsi[i]
            for j in range(2):
                _put(obs, n, i, 16 + j, vel[n, i, j] * cfg[INV_V_MAX + j], clip)
                obs[n, i, 21 + j] = prev_a[n, i, j]
            for j in range(3):
                obs[n, i, 18 + j] = 1.0 if i == j else 0.0
            if layer != VELOCITY:
                for j in range(2):
                    _put(obs, n, i, 23 + j, v_d[n, i, j] * cfg[INV_V_MAX + j], clip)
                    _put(obs, n, i, 25 + j, v_d_dot[n, i, j] * cfg[INV_ACC_SCALE + j], clip)
                    _put(obs, n, i, 27 + j, v_err[n, i, j] * cfg[INV_V_MAX + j], clip)
        flags[n, 4] = degen
        if not stepping:
            continue
        # reward, episode end and running indexes
        e_p = math.sqrt(q_err[n, 0] ** 2 + q_err[n, 1] ** 2 + q_err[n, 2] ** 2)
        e_s = math.sqrt(q_err[n, 3] ** 2 + q_err[n, 4] ** 2 + q_err[n, 5] ** 2)
        d2_min = math.inf  # squared: no square roots
        for i in range(3):
            k = (i + 1) % 3
            dx, dy = state[0, n, i] - state[0, n, k], state[1, n, i] - state[1, n, k]
            d2_min = min(d2_min, dx * dx + dy * dy)
        collision = d2_min < cfg[COLLISION] * cfg[COLLISION]
        diverged = (not finite) or e_p + e_s > cfg[DIVERGENCE] or degen
        terminated = collision or diverged
        flags[n, 0] = terminated
        flags[n, 1] = steps[n] >= cfg[MAX_CYCLES] and not terminated
        flags[n, 2] = collision
        flags[n, 3] = diverged
        effort = 0.0
        for i in range(3):
            cost = cfg[W_POSE] * e_p + cfg[W_SHAPE] * e_s
            cost += cfg[W_EFFORT] * (prev_a[n, i, 0] ** 2 + prev_a[n, i, 1] ** 2)
            if layer != VELOCITY:
                cost += cfg[W_VELOCITY] * norm2(v_err[n, i, 0], v_err[n, i, 1])
            reward[n, i] = -dt * cost - (cfg[W_FAILURE] if terminated else 0.0)
            effort += v_ref[n, i, 0] ** 2 + v_ref[n, i, 1] ** 2
        stats[n, 0] += dt * e_p
        stats[n, 1] += dt * e_s
        stats[n, 2] += dt * t * e_p
        stats[n, 3] += dt * t * e_s
        stats[n, 4] += dt * (e_p * e_p)
        stats[n, 5] += dt * (e_s * e_s)
        stats[n, 6] += dt * (effort / 3.0)
    if layer == RESIDUAL:  # the baseline compensator under the residual, in two passes
        sat = np.empty((max(hi - lo, 0), 3, 2))
        for n in range(lo, hi):
            if stepping or active[n]:
                saturation(v_d[n], vel[n], gains, sat[n - lo])
        for n in range(lo, hi):
            if stepping or active[n]:
                compensate(kind, theta[n], bounds[n], adapt, v_d[n], v_d_dot[n], vel[n], sat[n - lo], dt,
                           v_base[n])
                for i in range(3):
                    for j in range(2):
                        _put(obs, n, i, 29 + j, v_base[n, i, j] / ref_max[n, i, j], clip)
    return code

