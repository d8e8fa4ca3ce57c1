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

A step is one compiled call (:func:`formation_env._step_kernel.env_step`) over the
simulator's arrays, the plan table, the controller's state (v_d history, theta^) and the
buffers below; the Python here validates, allocates and hands out copies.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from formation_env import geometry
from formation_env.errors import ConfigError, InputError
from formation_env.planning import FormationPlan, PlanTable
from formation_env.rng import entropy_seed
from formation_env.robots import RobotParams
from formation_env.scenarios import Scenario, get_scenario
from formation_env.simulator import BatchSimulator

__all__ = ["ACTION_LAYERS", "DEFAULT_KAPPA", "FormationCore", "RewardWeights"]

ACTION_LAYERS = ("velocity", "compensation", "residual")
RESIDUAL_BASES = ("adaptive", "fixed", "none")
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



class FormationCore:
    """N formations of three robots as an RL task (see the module docstring).

    Args:
        num_formations: N.
        scenario: name in :data:`formation_env.scenarios.SCENARIOS` or a Scenario.
        action_layer: "velocity", "compensation" or "residual".
        robot: nominal robots (default: Pioneer 3-DX with laser, a = 0.2 m, Pioneer limits).
        dt: control period Ts [s]; substeps: RK4 substeps per Ts.
        max_cycles: steps before truncation (default: scenario.duration / dt = 600).
        kappa: control-layer gains (compensation and residual layers).
        residual_base: compensator under the residual ("adaptive", "fixed", "none").
        residual_scale: [m/s, rad/s] residual at |a| = 1.
        estimate_error: the baseline compensator's initial estimates are
            (1 + estimate_error) * nominal theta (the paper's 40 % error: -0.4).
        reward: reward weights.
        collision_distance: [m] two robots closer than this end the episode.
        divergence_error: ||q_err_P|| + ||q_err_S|| above this ends the episode.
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
        residual_base: str = "adaptive",
        residual_scale: tuple[float, float] = (0.2, 0.5),
        estimate_error: float = -0.4,
        reward: RewardWeights | None = None,
        collision_distance: float = 0.3,
        divergence_error: float = 5.0,
    ) -> None:
        if action_layer not in ACTION_LAYERS:
            raise ConfigError(f"unknown action_layer {action_layer!r}; known: {', '.join(ACTION_LAYERS)}")
        if residual_base not in RESIDUAL_BASES:
            raise ConfigError(f"unknown residual_base {residual_base!r}; known: {', '.join(RESIDUAL_BASES)}")
        if not -1.0 < estimate_error < 10.0:
            raise ConfigError(f"estimate_error must be in (-1, 10), got {estimate_error!r}")
        self.scenario = get_scenario(scenario)
        self.action_layer = action_layer
        self.robot = robot or RobotParams()
        self.sim = BatchSimulator(num_formations, self.robot, dt, substeps, self.scenario.randomization)
        self.n = self.sim.num_formations
        self.dt = self.sim.dt
        self._max_cycles_arg = max_cycles
        self.max_cycles = self._resolve_max_cycles()
        self.reward_weights = reward or RewardWeights()
        self.collision_distance = float(collision_distance)
        self.divergence_error = float(divergence_error)
        lim = self.robot.limits
        self.v_max = np.array([lim.u_max, lim.w_max])  # observation scale of velocities
        self.ref_max = self.robot.ref_max  # (3, 2) action scale and clip of v_ref
        self.acc_scale = np.where(np.isfinite([lim.du_max, lim.dw_max]), [lim.du_max, lim.dw_max], 1.0)
        self.residual_scale = np.asarray(residual_scale, dtype=np.float64)
        if self.residual_scale.shape != (2,) or np.any(self.residual_scale <= 0):
            raise ConfigError(f"residual_scale must be 2 values > 0, got {residual_scale!r}")
        self.kappa = tuple(kappa)
        self.residual_base = residual_base
        self.estimate_error = float(estimate_error)
        self._controller = self._make_controller() if action_layer != "velocity" else None
        self.obs_dim = {"velocity": 23, "compensation": 29, "residual": 31}[action_layer]
        self._plans: PlanTable | None = None
        n = self.n
        # buffers the step kernel writes (formation_env._step_kernel.env_step's ``buf``)
        self._buf = (np.zeros((n, 3, 3)), np.zeros((n, 3, 2)), *(np.zeros((n, 6)) for _ in range(4)),
                     *(np.zeros((n, 3, 2)) for _ in range(6)))
        self._obs = np.zeros((n, 3, self.obs_dim), np.float32)
        self._reward = np.zeros((n, 3))
        self._flags = np.zeros((n, 5), dtype=bool)  # terminated, truncated, collision, diverged, degenerate
        # running episode indexes: sum Ts ||e|| (P_F, S_F), sum t Ts ||e||, sum Ts ||e||^2, effort
        self._stats = np.zeros((n, 7))
        self._no_noise = np.zeros((n, 3, 5))
        self._everyone = np.ones(n, dtype=bool)
        self._cfg = self._kernel_config()
        if self._controller is not None:
            c = self._controller
            self._ctrl_static = (c.control.gain_array, c.control.saturation_array, c.differentiator.clip)
        self._no_comp = (0, np.zeros((n, 3, 6)), np.zeros((n, 2, 3, 6)), np.zeros(12), np.ones(4))

    def _kernel_config(self) -> np.ndarray:
        from formation_env import _step_kernel as k

        w = self.reward_weights
        cfg = np.zeros(k.CFG_SIZE)
        cfg[[k.DT, k.W_POSE, k.W_SHAPE, k.W_VELOCITY, k.W_EFFORT, k.W_FAILURE]] = (
            self.dt, w.pose, w.shape, w.velocity, w.effort, w.failure)
        cfg[[k.COLLISION, k.DIVERGENCE, k.MAX_CYCLES, k.LAYER, k.SUBSTEPS, k.OBS_CLIP]] = (
            self.collision_distance, self.divergence_error, self.max_cycles,
            ACTION_LAYERS.index(self.action_layer), self.sim.substeps, OBS_CLIP)
        cfg[k.RES_SCALE:k.RES_SCALE + 2] = self.residual_scale
        cfg[k.INV_V_MAX:k.INV_V_MAX + 2] = 1.0 / self.v_max
        cfg[k.INV_ACC_SCALE:k.INV_ACC_SCALE + 2] = 1.0 / self.acc_scale
        cfg[k.INV_ERR_SCALE:k.INV_ERR_SCALE + 6] = 1.0 / _ERR_SCALE
        cfg[k.INV_QDOT_SCALE:k.INV_QDOT_SCALE + 6] = 1.0 / _QDOT_SCALE
        return cfg

    # ------------------------------------------------------------------ construction
    def _resolve_max_cycles(self) -> int:
        if self._max_cycles_arg is not None:
            if int(self._max_cycles_arg) < 1:
                raise ConfigError(f"max_cycles must be >= 1, got {self._max_cycles_arg!r}")
            return int(self._max_cycles_arg)
        return int(round(self.scenario.duration / self.dt))

    def set_max_cycles(self, value: int | None) -> None:
        """Change the truncation length (None: the scenario's duration / dt)."""
        self._max_cycles_arg = value
        self.max_cycles = self._resolve_max_cycles()
        self._cfg = self._kernel_config()

    def _make_controller(self):
        from baselines.compensation import make_compensator
        from baselines.multilayer import MultiLayerController

        base = make_compensator(self.residual_base, (1.0 + self.estimate_error) * self.robot.theta)
        return MultiLayerController.for_robot(self._plan_at, self.kappa, base, self.robot, self.dt)

    def _plan_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._plan(t)

    @property
    def _plan(self) -> FormationPlan | None:
        """The formations' current plans (None before the first reset)."""
        return None if self._plans is None else self._plans.plan

    # ------------------------------------------------------------------ reset
    def set_scenario(self, scenario: str | Scenario) -> None:
        """Switch scenario (takes effect at the next reset of each formation)."""
        self.scenario = get_scenario(scenario)
        self.sim.randomization = self.scenario.randomization
        self.max_cycles = self._resolve_max_cycles()
        self._cfg = self._kernel_config()

    def reset(self, seed: int | None = None, indices: np.ndarray | None = None,
              options: dict[str, Any] | None = None) -> np.ndarray:
        """Start new episodes (all formations, or ``indices``); returns obs (N, 3, obs_dim).

        ``seed`` s gives formation k the seed s + k; without a seed each formation continues
        its own stream (its next episode). ``options``: {"scenario": name}.
        """
        self.restart(seed, indices, options)
        return self._obs.copy()

    def restart(self, seed: int | None = None, indices: np.ndarray | None = None,
                options: dict[str, Any] | None = None) -> None:
        """:meth:`reset` without copying the observations out (they are in ``_obs``)."""
        if options:
            unknown = set(options) - {"scenario"}
            if unknown:  # PettingZoo's own API test passes arbitrary options: warn, not raise
                warnings.warn(f"ignoring unknown reset option(s) {sorted(unknown)}; known: ['scenario']",
                              stacklevel=3)
            if "scenario" in options:
                self.set_scenario(options["scenario"])
        idx = np.arange(self.n) if indices is None else np.asarray(indices, dtype=np.int64)
        if self._plans is None and indices is not None:
            raise RuntimeError("the first reset must reset every formation (indices=None)")
        if seed is None and self._plans is None:
            seed = entropy_seed()
        # the simulator's seeding rule: formation k gets seed + k and episode 0; without a
        # seed, each formation its own next episode. The plan is drawn from the same keys.
        if seed is not None:
            if not isinstance(seed, (int, np.integer)) or seed < 0:
                raise InputError(f"seed must be an int >= 0, got {seed!r}")
            seed = int(seed)
            keys, episodes = np.uint64(seed) + idx.astype(np.uint64), np.zeros(idx.size, np.uint64)
        else:
            keys, episodes = self.sim._ep.seed[idx], self.sim._ep.episode[idx] + np.uint64(1)
        new_plan = self.scenario.make_plan(keys, episodes)
        if indices is None:
            self._plans = PlanTable(new_plan)
        else:
            self._plans.write(idx, new_plan)
        q0, _ = new_plan(np.zeros(idx.size))
        x0 = geometry.inverse(q0, check=False).reshape(-1, 3, 2)  # shapes checked by the plan
        heading = (np.pi / 2 - q0[:, 2])[:, None] * np.ones((1, 3))  # along the path
        pose0 = np.concatenate([x0, heading[..., None]], axis=-1)
        self.sim.reset(pose0, seed=seed, indices=None if indices is None else idx)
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
        self._run_kernel(False, active, self._buf[-1], ahead=0)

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
            raise RuntimeError("call reset() before step()")
        arr = np.asarray(action, dtype=np.float64)
        if arr.shape != (self.n, 3, 2):
            raise InputError(f"action must have shape ({self.n}, 3, 2) (formations, robots, "
                             f"[u, w]), got {arr.shape}")
        self.sim.apply_events()
        # a fresh observation array each step (cheaper than filling one buffer and copying
        # it out); a partial reset afterwards writes its rows into this same array
        self._obs = np.empty_like(self._obs)
        self._run_kernel(True, self._everyone, arr, ahead=1)

    def _run_kernel(self, stepping: bool, active: np.ndarray, action: np.ndarray, ahead: int) -> None:
        from formation_env import _step_kernel as k

        sim = self.sim
        noise = sim.measurement_noise(ahead)
        code = k.env_step(stepping, active, action, self._cfg, sim._state, sim._trig, sim._ep.step,
                          sim._ref_max,
                          sim._ep.delta, sim._coef, sim._a, sim._limits,
                          self._no_noise if noise is None else noise, self._plans.arrays,
                          self._ctrl_arrays(), self._comp_arrays(), self._buf, self._obs, self._reward,
                          self._flags, self._stats)
        if code == k.BAD_ACTION:
            raise InputError("action contains NaN or inf")
        if code == k.PATH_STOPPED:  # the plan's own check gives the message
            self._plan(sim.t)

    def _ctrl_arrays(self) -> tuple:
        c = self._controller
        if c is None:
            return _NO_CTRL_SCALARS + (self._buf[-1],)
        return self._ctrl_static + (c.differentiator.previous,)

    def _comp_arrays(self) -> tuple:
        comp = None if self._controller is None else self._controller.compensator
        if self.action_layer != "residual" or not hasattr(comp, "kernel_args"):
            return self._no_comp
        return comp.kernel_args()

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """The layers' signals at the last observation (views of the kernel's buffers, valid
        until the next step): t (N,), measured pose (N, 3, 3) and velocity (N, 3, 2), q,
        q_des, q_des_dot, q_err (N, 6), degenerate (N,); compensation and residual layers:
        v_d, v_d_dot, v_err (N, 3, 2); residual: v_ref_base (the baseline compensator's)."""
        if self._plans is None:
            return {}
        pose, vel, q, q_des, q_des_dot, q_err, v_d, v_d_dot, v_err, v_base, _, _ = self._buf
        s = {"t": self.sim.t, "pose": pose, "velocity": vel, "q": q, "q_des": q_des,
             "q_des_dot": q_des_dot, "q_err": q_err, "degenerate": self._flags[:, 4]}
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


#: control-layer parameters passed (unused) to the kernel for the velocity layer
_NO_CTRL_SCALARS = (np.ones(6), np.full(6, np.inf), np.full(2, np.inf))
