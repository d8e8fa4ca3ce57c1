"""The batched environment core: N formations, one implementation under every face.

The PettingZoo env, the centralised Gymnasium env and the SB3 VecEnv are thin views over
:class:`FormationCore`; N = 1 for the first two. The core owns the simulator (robot layer),
the planning layer and, for the ``compensation`` and ``residual`` action layers, the
control layer, the J^-1 / K_r^-1 conversion and a baseline compensator (imported lazily
from ``baselines``, so ``import formation_env`` does not pull them in).

Where the agent acts (``action_layer``), per robot, with a normalised action a in [-1, 1]^2:

* ``velocity``: v_ref = a * ref_max (the robot layer's input; ref_max = [u_max th4,
  w_max th6] per robot, ~[0.75 m/s, 1.88 rad/s] for the Pioneer).
* ``compensation``: same mapping; the agent replaces the compensation layer and observes
  v_d, v_d_dot, v and the velocity error.
* ``residual``: v_ref = v_ref_base + a * residual_scale, v_ref_base from the baseline
  compensator (adaptive by default); a = 0 gives the baseline exactly.
v_ref is then clipped to +-ref_max (the servo accepts no more).

A step is one compiled call (:func:`formation_env.envs.kernels.env_step`) over the
simulator's arrays, the plan table, the controller's state (v_d history, theta^) and the
buffers below (with ``num_threads`` T > 1: T calls at once, over contiguous formation
ranges, same numbers); the Python here validates, allocates and hands out copies.
"""

from __future__ import annotations

import copy
import inspect
import numbers
import warnings
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from formation_env import geometry
from formation_env.compensation import COMPENSATORS, Compensator, make_compensator
from formation_env.envs.action_layers import ACTION_LAYERS
from formation_env.envs.scenarios import Scenario, get_scenario
from formation_env.errors import ConfigError, InputError, ResetNeeded
from formation_env.planning import FormationPlan, PlanTable
from formation_env.robot.params import RobotParams, preset_theta
from formation_env.sim.rng import NOISE_METHODS, entropy_seed, formation_keys
from formation_env.sim.simulator import BatchSimulator
from formation_env.validation import action_array, as_finite_array, config_int, config_real

__all__ = ["ACTION_LAYERS", "DEFAULT_KAPPA", "FormationCore", "RewardWeights", "make_core"]

#: Control-layer gains (eq. 6); equal to baselines.paper_config.PaperSettings.kappa.
DEFAULT_KAPPA = (1.3,) * 6
_ERR_SCALE = np.array([1.0, 1.0, np.pi, 1.0, 1.0, np.pi])  # q_err [m, m, rad, m, m, rad]
_QDOT_SCALE = np.array([0.5, 0.5, 1.0, 0.5, 0.5, 1.0])  # q_des_dot [m/s, rad/s]
OBS_CLIP = 10.0


@dataclass(frozen=True)
class RewardWeights:
    """Cooperative reward per step (shared by the three robots):

    r_i = -Ts (pose ||q_err_P|| + shape ||q_err_S|| + velocity ||v_d,i - v_i||
               + effort ||a_i||^2) - failure [terminated by collision/divergence]

    for robot i: the formation terms are the team's, the velocity-tracking and effort
    terms the robot's own (credit where it is due: each robot's compensation layer tracks
    its own v_d). With velocity = effort = 0 the return is -(IAE_P + IAE_S), the paper's.
    """

    pose: float = 1.0
    shape: float = 1.0
    velocity: float = 0.1
    effort: float = 0.01
    failure: float = 10.0

    def __post_init__(self) -> None:
        for f in fields(self):  # finite and >= 0: a NaN weight would poison every return
            object.__setattr__(self, f.name, config_real(getattr(self, f.name), f"RewardWeights.{f.name}",
                                                         low=0.0))

    @classmethod
    def coerce(cls, value: RewardWeights | Mapping[str, float] | None) -> RewardWeights:
        """A RewardWeights from itself, None (the defaults) or a dict of overrides
        ({"velocity": 0.5}, as the ``train`` configs write them)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            unknown = sorted(set(value) - {f.name for f in fields(cls)})
            if unknown:
                raise ConfigError(f"unknown reward weight(s) {unknown}; known: "
                                  f"{', '.join(f.name for f in fields(cls))}")
            return cls(**value)
        raise ConfigError(f"reward must be a RewardWeights or a dict of weights, got {type(value).__name__}")


def coerce_robot(value: RobotParams | str | Sequence[str | Sequence[float]] | None) -> RobotParams:
    """RobotParams from itself, None (the Pioneer default), a preset name ("robulab10"), or
    one entry per robot, each a preset name or its own theta (6 values of eq. 8): a
    heterogeneous formation such as ["pioneer2", "pioneer3dx", (0.3, 0.25, 0, 1, 0, 1)]
    (a = 0.2 m and the Pioneer limits; build a RobotParams for other a or limits)."""
    if value is None:
        return RobotParams()
    if isinstance(value, RobotParams):
        return value
    if isinstance(value, str):
        return RobotParams.from_presets(value)
    if isinstance(value, (list, tuple)) and len(value) == 3:
        rows = [preset_theta(v) if isinstance(v, str) else as_finite_array(v, f"robot[{i}] theta")
                for i, v in enumerate(value)]
        for i, row in enumerate(rows):
            if row.shape != (6,):
                raise ConfigError(f"robot[{i}]: a preset name or 6 theta values, got shape {row.shape}")
        return RobotParams(theta=np.stack(rows))
    raise ConfigError(f"robot must be a RobotParams, a preset name or three presets / theta vectors, "
                      f"got {type(value).__name__}")


def coerce_kappa(value: float | Sequence[float], dt: float) -> tuple[float, ...]:
    """The six control-layer gains of eq. 6 [1/s] from one scalar or six values.

    Each must be finite, > 0 and below 2 / dt: eq. 6 run every Ts makes the error of an
    ideal inner loop evolve as e+ = (1 - kappa Ts) e, which diverges for kappa Ts > 2 (and
    a huge kappa overflows the observations)."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        value = (value,) * 6
    try:
        gains = tuple(value)
    except TypeError:
        raise ConfigError(f"kappa must be a number or 6 numbers, got {type(value).__name__}") from None
    if len(gains) != 6:
        raise ConfigError(f"kappa must be a number or 6 numbers, got {len(gains)}")
    out = tuple(config_real(k, f"kappa[{i}]", low=0.0, strict=True) for i, k in enumerate(gains))
    if max(out) * dt >= 2.0:
        raise ConfigError(f"kappa * dt must be < 2 (the discrete control loop of eq. 6 is unstable "
                          f"beyond), got kappa {max(out):g} with dt {dt:g}")
    return out



class FormationCore:
    """N formations of three robots as an RL task (see the module docstring).

    Args:
        num_formations: N.
        scenario: name in :data:`formation_env.envs.scenarios.SCENARIOS` or a Scenario.
        action_layer: "velocity", "compensation" or "residual".
        robot: nominal robots (default: Pioneer 3-DX with laser, a = 0.2 m, Pioneer limits).
        dt: control period Ts [s]; substeps: RK4 substeps per Ts.
        max_cycles: steps before truncation (default: scenario.duration / dt = 600).
        kappa: control-layer gains (compensation and residual layers).
        residual_base: compensator under the residual: a name of
            :data:`formation_env.compensation.COMPENSATORS` ("none", "fixed", "adaptive",
            built from the nominal theta and ``estimate_error``), or a
            :class:`~formation_env.compensation.Compensator` instance the compiled step can
            run (:meth:`~formation_env.compensation.Compensator.kernel_args`: the three and
            their subclasses with other gains or estimates; the env runs a copy). Any other
            compensator is a ConfigError: run it through the ``velocity`` layer instead
            (:class:`~formation_env.control.MultiLayerController` computes v_ref in numpy).
        residual_scale: [m/s, rad/s] residual at |a| = 1.
        estimate_error: the baseline compensator's initial estimates are
            (1 + estimate_error) * nominal theta (the paper's 40 % error: -0.4).
        reward: reward weights.
        collision_distance: [m] two robots closer than this end the episode.
        divergence_error: ||q_err_P|| + ||q_err_S|| above this ends the episode.
        noise_method: the sensor noise's normals, "box-muller" (default) or "ziggurat"
            (~6x cheaper, other numbers; the noisy scenarios' largest cost at large N).
        num_threads: threads a step runs in (default 1). The formations are split into
            that many contiguous ranges, each stepped by the compiled kernel (which
            releases the GIL) in its own thread, the first in the caller's; the numbers
            are the same as with one thread, bit for bit. Worth it at large N only (a
            thread hand-off costs ~20-50 us; resets and infos stay single-threaded).
    """

    def __init__(
        self,
        num_formations: int = 1,
        scenario: str | Scenario = "paper",
        action_layer: str = "velocity",
        robot: RobotParams | None = None,
        dt: float = 0.1,
        substeps: int = 4,
        max_cycles: int | None = None,
        kappa: tuple[float, ...] = DEFAULT_KAPPA,
        residual_base: str | Compensator = "adaptive",
        residual_scale: tuple[float, float] = (0.2, 0.5),
        estimate_error: float = -0.4,
        reward: RewardWeights | None = None,
        collision_distance: float = 0.3,
        divergence_error: float = 5.0,
        noise_method: str = "box-muller",
        num_threads: int = 1,
    ) -> None:
        self.layer = ACTION_LAYERS.resolve(action_layer)  # a ConfigError naming the known ones
        if not isinstance(residual_base, Compensator):
            COMPENSATORS.resolve(residual_base, "residual_base")  # a ConfigError naming the known ones
        estimate_error = config_real(estimate_error, "estimate_error")
        if not -1.0 < estimate_error < 10.0:
            raise ConfigError(f"estimate_error must be in (-1, 10), got {estimate_error!r}")
        self._scenario = get_scenario(scenario)
        self.action_layer = action_layer
        self.robot = coerce_robot(robot)
        lim = self.robot.limits
        if action_layer != "residual" and not np.isfinite(self.robot.ref_max).all():
            raise ConfigError(f"action_layer {action_layer!r} maps actions to v_ref = a * ref_max and "
                              f"needs finite velocity limits (ActuatorLimits u_max, w_max), got "
                              f"{lim.u_max}, {lim.w_max}")
        self.sim = BatchSimulator(num_formations, self.robot, dt, substeps, self._scenario.randomization,
                                  noise_method)
        self.n = self.sim.num_formations
        self.dt = self.sim.dt
        self._max_cycles_arg = None if max_cycles is None else config_int(max_cycles, "max_cycles")
        self._max_cycles = self._resolve_max_cycles(self._max_cycles_arg, self._scenario)
        self.reward_weights = RewardWeights.coerce(reward)
        # squared distances in the kernel: a negative or NaN distance must not pass as |d|
        self.collision_distance = config_real(collision_distance, "collision_distance", low=0.0)
        self.divergence_error = config_real(divergence_error, "divergence_error", low=0.0, strict=True,
                                            allow_inf=True)
        # observation scales; a limit switched off (inf) is observed in plain units, not as 0
        self.v_max = np.where(np.isfinite([lim.u_max, lim.w_max]), [lim.u_max, lim.w_max], 1.0)
        self.ref_max = self.robot.ref_max  # (3, 2) action scale and clip of v_ref
        self.acc_scale = np.where(np.isfinite([lim.du_max, lim.dw_max]), [lim.du_max, lim.dw_max], 1.0)
        try:
            scale = tuple(config_real(v, f"residual_scale[{i}]", low=0.0, strict=True)
                          for i, v in enumerate(residual_scale))
        except TypeError:
            scale = ()
        if len(scale) != 2:
            raise ConfigError(f"residual_scale must be 2 values > 0 [m/s, rad/s], got {residual_scale!r}")
        self.residual_scale = np.array(scale)
        self.kappa = coerce_kappa(kappa, self.dt)
        self.residual_base = residual_base
        self.estimate_error = estimate_error
        self._controller = self._make_controller() if action_layer != "velocity" else None
        self.obs_dim = {"velocity": 23, "compensation": 29, "residual": 31}[action_layer]
        self._plans: PlanTable | None = None
        n = self.n
        # buffers the step kernel writes (formation_env.envs.kernels.env_step's ``buf``)
        self._buf = (np.zeros((n, 3, 3)), np.zeros((n, 3, 2)), *(np.zeros((n, 6)) for _ in range(4)),
                     *(np.zeros((n, 3, 2)) for _ in range(6)))
        self._obs = np.zeros((n, 3, self.obs_dim), np.float32)
        self._reward = np.zeros((n, 3))
        self._flags = np.zeros((n, 5), dtype=bool)  # terminated, truncated, collision, diverged, degenerate
        # running episode indexes: sum Ts ||e|| (P_F, S_F), sum t Ts ||e||, sum Ts ||e||^2, effort
        self._stats = np.zeros((n, 7))
        self._everyone = np.ones(n, dtype=bool)
        self._cfg = self._kernel_config()
        if self._controller is not None:
            c = self._controller
            self._ctrl_static = (c.control.gain_array, c.control.saturation_array, c.differentiator.clip)
        self._no_comp = (0, np.zeros((n, 3, 6)), np.zeros((n, 2, 3, 6)), np.zeros(12), np.ones(4))
        self.num_threads = config_int(num_threads, "num_threads")
        # contiguous formation ranges, one per thread (no more threads than formations)
        bounds = np.linspace(0, n, min(self.num_threads, n) + 1).round().astype(int).tolist()
        self._ranges = tuple(zip(bounds[:-1], bounds[1:], strict=True))
        self._pool: ThreadPoolExecutor | None = None
        if len(self._ranges) > 1:
            self._pool = ThreadPoolExecutor(len(self._ranges) - 1, thread_name_prefix="formation_env")

    def _kernel_config(self) -> np.ndarray:
        from formation_env.envs import kernels as k

        w = self.reward_weights
        cfg = np.zeros(k.CFG_SIZE)
        cfg[[k.DT, k.W_POSE, k.W_SHAPE, k.W_VELOCITY, k.W_EFFORT, k.W_FAILURE]] = (
            self.dt, w.pose, w.shape, w.velocity, w.effort, w.failure)
        cfg[[k.COLLISION, k.DIVERGENCE, k.MAX_CYCLES, k.LAYER, k.SUBSTEPS, k.OBS_CLIP]] = (
            self.collision_distance, self.divergence_error, self.max_cycles,
            self.layer.code, self.sim.substeps, OBS_CLIP)
        cfg[k.RES_SCALE:k.RES_SCALE + 2] = self.residual_scale
        cfg[k.INV_V_MAX:k.INV_V_MAX + 2] = 1.0 / self.v_max
        cfg[k.INV_ACC_SCALE:k.INV_ACC_SCALE + 2] = 1.0 / self.acc_scale
        cfg[k.INV_ERR_SCALE:k.INV_ERR_SCALE + 6] = 1.0 / _ERR_SCALE
        cfg[k.INV_QDOT_SCALE:k.INV_QDOT_SCALE + 6] = 1.0 / _QDOT_SCALE
        r = self.sim.randomization  # the kernel draws the sensor noise itself
        cfg[k.HAS_NOISE] = NOISE_METHODS.index(self.sim.noise_method) + 1 if r.has_noise else 0
        cfg[k.NOISE_STD:k.NOISE_STD + 5] = (*r.pose_noise, *r.vel_noise)
        return cfg

    # ------------------------------------------------------------------ construction
    def _resolve_max_cycles(self, value: int | None, scenario: Scenario) -> int:
        if value is not None:
            return value
        return max(1, int(round(scenario.duration / self.dt)))

    @property
    def max_cycles(self) -> int:
        """Steps before truncation (settable; None: the scenario's duration / dt)."""
        return self._max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int | None) -> None:
        self.set_max_cycles(value)

    def set_max_cycles(self, value: int | None) -> None:
        """Change the truncation length (None: the scenario's duration / dt)."""
        arg = None if value is None else config_int(value, "max_cycles")
        self._max_cycles_arg = arg
        self._max_cycles = self._resolve_max_cycles(arg, self._scenario)
        self._cfg = self._kernel_config()

    def _make_controller(self):
        from formation_env.control.multilayer import MultiLayerController

        if isinstance(self.residual_base, Compensator):
            base = compiled_compensator(self.residual_base, self.n)
        else:
            base = make_compensator(self.residual_base, (1.0 + self.estimate_error) * self.robot.theta)
        return MultiLayerController.for_robot(self._plan_at, self.kappa, base, self.robot, self.dt)

    def _plan_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._plan(t)

    @property
    def _plan(self) -> FormationPlan | None:
        """The formations' current plans (None before the first reset)."""
        return None if self._plans is None else self._plans.plan

    # ------------------------------------------------------------------ reset
    @property
    def scenario(self) -> Scenario:
        """The scenario new episodes are drawn from (settable: a name or a Scenario; takes
        effect at each formation's next reset, auto-resets included)."""
        return self._scenario

    @scenario.setter
    def scenario(self, value: str | Scenario) -> None:
        self.set_scenario(value)

    def set_scenario(self, scenario: str | Scenario) -> None:
        """Switch scenario (takes effect at the next reset of each formation)."""
        new = get_scenario(scenario)
        self._scenario = new
        self.sim.randomization = new.randomization
        self._max_cycles = self._resolve_max_cycles(self._max_cycles_arg, new)
        self._cfg = self._kernel_config()

    @property
    def started(self) -> bool:
        """True once reset() has run (step() needs it)."""
        return self._plans is not None

    def reset(self, seed: int | None = None, indices: np.ndarray | None = None,
              options: dict[str, Any] | None = None) -> np.ndarray:
        """Start new episodes (all formations, or ``indices``); returns obs (N, 3, obs_dim).

        ``seed`` s gives formation k the seed s + k; without a seed each formation continues
        its own stream (its next episode). ``options``: {"scenario": name or Scenario}
        (a user's task too: :meth:`formation_env.envs.scenarios.Scenario.from_trajectory`).
        """
        self.restart(seed, indices, options)
        return self._obs.copy()

    def restart(self, seed: int | None = None, indices: np.ndarray | None = None,
                options: dict[str, Any] | None = None) -> None:
        """:meth:`reset` without copying the observations out (they are in ``_obs``).

        Every argument is checked before anything changes: a rejected reset changes nothing."""
        scenario, unknown = parse_reset_options(options)
        warn_unknown_options(unknown, stacklevel=4)
        first = self._plans is None
        if first and indices is not None:
            raise ResetNeeded("the first reset must reset every formation (indices=None)")
        idx = np.arange(self.n) if indices is None else self.sim._indices(indices)
        if seed is not None:
            keys, episodes = formation_keys(seed, idx), np.zeros(idx.size, np.uint64)
        elif first:
            keys, episodes = formation_keys(entropy_seed(), idx), np.zeros(idx.size, np.uint64)
        else:
            keys, episodes = self.sim._ep.seed[idx], self.sim._ep.episode[idx] + np.uint64(1)
        # the simulator's seeding rule: formation k gets seed + k and episode 0; without a
        # seed, each formation its own next episode. The plan is drawn from the same keys.
        new_plan = (scenario or self._scenario).make_plan(keys, episodes, dt=self.dt)  # on our grid
        if scenario is not None:
            self.set_scenario(scenario)
        if indices is None:
            self._plans = PlanTable(new_plan)
        else:
            self._plans.write(idx, new_plan)
        q0, _ = new_plan(np.zeros(idx.size))
        x0 = geometry.inverse(q0, check=False).reshape(-1, 3, 2)  # shapes checked by the plan
        heading = (np.pi / 2 - q0[:, 2])[:, None] * np.ones((1, 3))  # along the path
        pose0 = np.concatenate([x0, heading[..., None]], axis=-1)
        if seed is None and not first:
            self.sim.reset(pose0, indices=idx)
        else:
            self.sim.reset(pose0, seed=keys, indices=idx)
        self._buf[-1][idx] = 0.0  # previous action
        if self._controller is not None:
            self._controller.reset(self.n, None if indices is None else idx)
        self._stats[idx] = 0.0
        if indices is None:
            active = self._everyone
            self._obs = np.empty_like(self._obs)  # never write into an array handed out
        else:
            active = np.zeros(self.n, dtype=bool)
            active[idx] = True
        self._run_kernel(False, active, self._buf[-1])

    # ------------------------------------------------------------------ step
    def step(self, action: object) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Advance all formations; returns (obs (N, 3, D), reward (N, 3) per robot,
        terminated (N,), truncated (N,), info).

        ``action``: (N, 3, 2) normalised [u, w] per robot; clipped to [-1, 1] and mapped to
        v_ref as the module docstring says. Wrong shape or NaN/inf raise InputError (and
        nothing is advanced).
        """
        self.advance(action)
        f = self._flags
        info = {"collision": f[:, 2].copy(), "diverged": f[:, 3].copy(), "t": self.sim.t}
        return self._obs.copy(), self._reward.copy(), f[:, 0].copy(), f[:, 1].copy(), info

    def advance(self, action: object) -> None:
        """:meth:`step` without building its return values: the results are in ``_obs``
        (N, 3, D), a new array each step, and in the buffers ``_reward`` (N, 3) and
        ``_flags`` (N, 5: terminated, truncated, collision, diverged, degenerate), valid
        until the next step."""
        if self._plans is None:
            raise ResetNeeded("step() before reset(); call reset() first")
        arr = action_array(action, (self.n, 3, 2), "action", "(formations, robots, [u, w])")
        # checked here, before the payload events and the kernel change anything
        if not np.isfinite(arr).all():
            raise InputError("action contains NaN or inf")
        # (the kernel applies the payload events due, before it integrates)
        # a fresh observation array each step (cheaper than filling one buffer and copying
        # it out); a partial reset afterwards writes its rows into this same array
        self._obs = np.empty_like(self._obs)
        self._run_kernel(True, self._everyone, arr)

    def _run_kernel(self, stepping: bool, active: np.ndarray, action: np.ndarray) -> None:
        from formation_env.envs import kernels as k

        sim = self.sim
        ep = sim._ep
        args = (stepping, active, action, self._cfg, sim._state, sim._trig, ep.step,
                sim._ref_max, ep.delta, sim._coef, sim._a, sim._limits,
                (ep.seed, ep.episode, ep.theta, ep.payload_at, ep.payload_factor),
                self._plans.arrays, self._ctrl_arrays(), self._comp_arrays(), self._buf, self._obs,
                self._reward, self._flags, self._stats)
        if self._pool is None or not stepping:  # a reset's few formations: one call
            code = k.env_step(*args, 0, self.n)
        else:  # the other ranges in the pool, the first here; all finish before we return
            futures = [self._pool.submit(k.env_step, *args, lo, hi) for lo, hi in self._ranges[1:]]
            try:
                code = k.env_step(*args, *self._ranges[0])
            finally:
                codes = [f.result() for f in futures]  # re-raises a thread's error
            code = max([code, *codes])  # PATH_STOPPED (2) over OK (0)
        if code == k.PATH_STOPPED:  # the plan's own check gives the message
            self._plan(sim.t)

    def close(self) -> None:
        """Stop the step threads (num_threads > 1); the core still works afterwards, in one
        thread. Idle threads also end when the core is garbage collected."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def _ctrl_arrays(self) -> tuple:
        c = self._controller
        if c is None:
            return _NO_CTRL_SCALARS + (self._buf[-1],)
        return self._ctrl_static + (c.differentiator.previous,)

    def _comp_arrays(self) -> tuple:
        if self.action_layer != "residual":
            return self._no_comp
        return self._controller.compensator.kernel_args()  # checked by compiled_compensator

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """The layers' signals at the last observation (views of the kernel's buffers, valid
        until the next step): t (N,), measured pose (N, 3, 3) and velocity (N, 3, 2), q,
        q_des, q_des_dot, q_err (N, 6), degenerate (N,), v_ref (N, 3, 2) the references of
        the last step (after a reset: those of the episode before); compensation and residual
        layers: v_d, v_d_dot, v_err (N, 3, 2); residual: v_ref_base (the baseline's)."""
        if self._plans is None:
            return {}
        pose, vel, q, q_des, q_des_dot, q_err, v_d, v_d_dot, v_err, v_base, v_ref, _ = self._buf
        s = {"t": self.sim.t, "pose": pose, "velocity": vel, "q": q, "q_des": q_des,
             "q_des_dot": q_des_dot, "q_err": q_err, "degenerate": self._flags[:, 4],
             "v_ref": v_ref}
        if self.action_layer != "velocity":
            s.update(v_d=v_d, v_d_dot=v_d_dot, v_err=v_err)
        if self.action_layer == "residual":
            s["v_ref_base"] = v_base
        return s

    def episode_metrics(self, indices: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Running indexes of the current episodes, (N,) or (len(indices),): IAE/ITAE of P_F
        and S_F (Table I's, sum Ts ||e|| and sum t Ts ||e||), RMSE_P/RMSE_S = sqrt(mean
        ||e||^2) and effort = sum Ts mean_i ||v_ref_i||^2 [(m/s)^2 s + (rad/s)^2 s]."""
        sel = slice(None) if indices is None else np.asarray(indices)
        st = self._stats[sel]  # a copy for an index array, a view for all
        duration = np.maximum(self.sim._ep.step[sel] * self.dt, self.dt)
        return {"IAE_P": st[:, 0].copy(), "IAE_S": st[:, 1].copy(),
                "ITAE_P": st[:, 2].copy(), "ITAE_S": st[:, 3].copy(),
                "RMSE_P": np.sqrt(st[:, 4] / duration), "RMSE_S": np.sqrt(st[:, 5] / duration),
                "effort": st[:, 6].copy()}


def compiled_compensator(comp: Compensator, num_formations: int) -> Compensator:
    """A copy of ``comp`` for the compiled step, reset for ``num_formations``; ConfigError
    if the step cannot run it as it is: no compiled form, or a subclass whose own
    ``__call__`` overrides the compiled one it would inherit (the step would run the
    parent's equations, not the subclass's code)."""
    name = type(comp).__name__

    def owner(attr: str) -> type:
        return next(c for c in type(comp).__mro__ if attr in c.__dict__)

    call, compiled = owner("__call__"), owner("kernel_args")
    if compiled is Compensator or (call is not compiled and issubclass(call, compiled)):
        raise ConfigError(f"residual_base {name} has no compiled form (its __call__ is Python and "
                          f"kernel_args() is not its own); the residual layer runs its base inside the "
                          f"compiled step: give a name ({', '.join(COMPENSATORS)}) or an instance of "
                          f"those classes, or run {name} through action_layer='velocity' with "
                          f"formation_env.control.MultiLayerController")
    comp = copy.deepcopy(comp)  # the env's state (theta^ adapts) is its own, not the caller's
    try:
        comp.reset(num_formations)
        args = comp.kernel_args()
    except (ValueError, TypeError) as exc:  # e.g. estimates (N', 3, 6) for another N
        raise ConfigError(f"residual_base {name} cannot run {num_formations} formations: {exc}") from exc
    if args is None:
        raise ConfigError(f"residual_base {name}: kernel_args() returned None (no compiled form)")
    return comp


def parse_reset_options(options: object) -> tuple[Scenario | None, set[str]]:
    """(the scenario named by ``options["scenario"]`` or None, the unknown keys) of reset
    options: a dict or None (InputError otherwise); an unknown scenario is a ConfigError."""
    if options is None:
        return None, set()
    if not isinstance(options, Mapping):
        raise InputError(f"options must be a dict or None, got {type(options).__name__}")
    scenario = get_scenario(options["scenario"]) if "scenario" in options else None
    return scenario, set(options) - {"scenario"}


def warn_unknown_options(unknown: set[str], stacklevel: int) -> None:
    """Warn, not raise: PettingZoo's own API test passes arbitrary reset options."""
    if unknown:
        warnings.warn(f"ignoring unknown reset option(s) {sorted(unknown)}; known: ['scenario']",
                      stacklevel=stacklevel)


def make_core(num_formations: int, owner: str, **kwargs: Any) -> FormationCore:
    """FormationCore(num_formations, **kwargs) for a face called ``owner``; an unknown
    keyword is a ConfigError listing the known ones (not a TypeError from deep inside)."""
    known = [p for p in inspect.signature(FormationCore.__init__).parameters
             if p not in ("self", "num_formations")]
    unknown = sorted(set(kwargs) - set(known))
    if unknown:
        raise ConfigError(f"{owner}: unknown argument(s) {unknown}; known: {', '.join(known)}")
    return FormationCore(num_formations, **kwargs)


#: control-layer parameters passed (unused) to the kernel for the velocity layer
_NO_CTRL_SCALARS = (np.ones(6), np.full(6, np.inf), np.full(2, np.inf))
