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
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from formation_env import geometry
from formation_env.errors import ConfigError, InputError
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


_ONE_HOT = np.eye(3)  # robot index features, row i for robot i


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
        self._plan = None
        self._prev_action = np.zeros((self.n, 3, 2))
        self.signals: dict[str, np.ndarray] = {}
        self._obs_buf = np.zeros((self.n, 3, self.obs_dim))
        # running episode indexes of each formation (see episode_metrics)
        self._iae = np.zeros((self.n, 2))  # sum Ts ||e|| of P_F and S_F
        self._itae = np.zeros((self.n, 2))  # sum t Ts ||e||
        self._sse = np.zeros((self.n, 2))  # sum Ts ||e||^2
        self._effort = np.zeros(self.n)  # sum Ts mean_i ||v_ref_i||^2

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

    def _make_controller(self):
        from baselines.compensation import make_compensator
        from baselines.multilayer import MultiLayerController

        base = make_compensator(self.residual_base, (1.0 + self.estimate_error) * self.robot.theta)
        return MultiLayerController.for_robot(self._plan_at, self.kappa, base, self.robot, self.dt)

    def _plan_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._plan(t)

    # ------------------------------------------------------------------ reset
    def set_scenario(self, scenario: str | Scenario) -> None:
        """Switch scenario (takes effect at the next reset of each formation)."""
        self.scenario = get_scenario(scenario)
        self.sim.randomization = self.scenario.randomization
        self.max_cycles = self._resolve_max_cycles()

    def reset(self, seed: int | None = None, indices: np.ndarray | None = None,
              options: dict[str, Any] | None = None) -> np.ndarray:
        """Start new episodes (all formations, or ``indices``); returns obs (N, 3, obs_dim).

        ``seed`` s gives formation k the seed s + k; without a seed each formation continues
        its own stream (its next episode). ``options``: {"scenario": name}.
        """
        if options:
            unknown = set(options) - {"scenario"}
            if unknown:  # PettingZoo's own API test passes arbitrary options: warn, not raise
                warnings.warn(f"ignoring unknown reset option(s) {sorted(unknown)}; known: ['scenario']",
                              stacklevel=3)
            if "scenario" in options:
                self.set_scenario(options["scenario"])
        idx = np.arange(self.n) if indices is None else np.asarray(indices, dtype=np.int64)
        if self._plan is None and indices is not None:
            raise RuntimeError("the first reset must reset every formation (indices=None)")
        if seed is None and self._plan is None:
            seed = entropy_seed()
        # the simulator's seeding rule: formation k gets seed + k and episode 0; without a
        # seed, each formation its own next episode. The plan is drawn from the same keys.
        if seed is not None:
            if not isinstance(seed, (int, np.integer)) or seed < 0:
                raise InputError(f"seed must be an int >= 0, got {seed!r}")
            seed = int(seed)
            keys, episodes = np.uint64(seed) + idx.astype(np.uint64), np.zeros(idx.size, np.uint64)
        else:
            keys, episodes = self.sim.seeds[idx], self.sim.episodes[idx] + np.uint64(1)
        new_plan = self.scenario.make_plan(keys, episodes)
        self._plan = new_plan if indices is None else self._plan.replace(idx, new_plan)
        q0, _ = new_plan(np.zeros(idx.size))
        x0 = geometry.inverse(q0).reshape(-1, 3, 2)
        heading = (np.pi / 2 - q0[:, 2])[:, None] * np.ones((1, 3))  # along the path
        pose0 = np.concatenate([x0, heading[..., None]], axis=-1)
        self.sim.reset(pose0, seed=seed, indices=None if indices is None else idx)
        self._prev_action[idx] = 0.0
        if self._controller is not None:
            self._controller.reset(self.n, None if indices is None else idx)
        for stat in (self._iae, self._itae, self._sse, self._effort):
            stat[idx] = 0.0
        return self._observe()

    # ------------------------------------------------------------------ step
    def check_action(self, action: object) -> np.ndarray:
        """Validate an (N, 3, 2) action batch (clear errors for shape and NaN/inf)."""
        arr = np.asarray(action, dtype=np.float64)
        if arr.shape != (self.n, 3, 2):
            raise InputError(f"action must have shape ({self.n}, 3, 2) (formations, robots, "
                             f"[u, w]), got {arr.shape}")
        if not np.isfinite(arr).all():
            raise InputError("action contains NaN or inf")
        return arr

    def v_ref(self, a: np.ndarray) -> np.ndarray:
        """Map normalised actions (N, 3, 2), already clipped to [-1, 1], to velocity
        references [m/s, rad/s]."""
        if self.action_layer == "residual":
            v = self.signals["v_ref_base"] + a * self.residual_scale
        else:
            v = a * self.ref_max
        return np.clip(v, -self.ref_max, self.ref_max)

    def step(self, action: object) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Advance all formations; returns (obs (N, 3, D), reward (N, 3) per robot,
        terminated (N,), truncated (N,), info)."""
        a = np.clip(self.check_action(action), -1.0, 1.0)
        v_ref = self.v_ref(a)
        self.sim.step(v_ref)
        self._prev_action = a
        diverged = self.sim.zero_diverged()  # keeps observations finite; the episode ends
        obs = self._observe()
        s = self.signals
        err_p = np.linalg.norm(s["q_err"][:, :3], axis=-1)
        err_s = np.linalg.norm(s["q_err"][:, 3:], axis=-1)
        t = self.sim.t
        err = np.stack([err_p, err_s], -1)
        self._iae += self.dt * err
        self._itae += self.dt * t[:, None] * err
        self._sse += self.dt * err**2
        self._effort += self.dt * (v_ref**2).sum(-1).mean(-1)
        collision = self._min_distance() < self.collision_distance
        diverged = diverged | (err_p + err_s > self.divergence_error) | s["degenerate"]
        terminated = collision | diverged
        truncated = (self.sim.step_count >= self.max_cycles) & ~terminated
        w = self.reward_weights
        # formation terms shared by the team; tracking and effort terms each robot's own
        cost = (w.pose * err_p + w.shape * err_s)[:, None] + w.effort * (a**2).sum(-1)
        if "v_err" in s:
            cost = cost + w.velocity * np.linalg.norm(s["v_err"], axis=-1)
        reward = -self.dt * cost - (w.failure * terminated)[:, None]
        info = {"collision": collision, "diverged": diverged, "t": t}
        return obs, reward, terminated, truncated, info

    def episode_metrics(self) -> dict[str, np.ndarray]:
        """Running indexes (N,) of the current episodes: IAE/ITAE of P_F and S_F (Table I's,
        sum Ts ||e|| and sum t Ts ||e||), RMSE_P/RMSE_S = sqrt(mean ||e||^2) and effort =
        sum Ts mean_i ||v_ref_i||^2 [(m/s)^2 s + (rad/s)^2 s]."""
        duration = np.maximum(self.sim.t, self.dt)
        return {"IAE_P": self._iae[:, 0].copy(), "IAE_S": self._iae[:, 1].copy(),
                "ITAE_P": self._itae[:, 0].copy(), "ITAE_S": self._itae[:, 1].copy(),
                "RMSE_P": np.sqrt(self._sse[:, 0] / duration), "RMSE_S": np.sqrt(self._sse[:, 1] / duration),
                "effort": self._effort.copy()}

    def _min_distance(self) -> np.ndarray:
        x = self.sim.positions.reshape(self.n, 3, 2)
        d01 = np.hypot(*(x[:, 0] - x[:, 1]).T)
        d02 = np.hypot(*(x[:, 0] - x[:, 2]).T)
        d12 = np.hypot(*(x[:, 1] - x[:, 2]).T)
        return np.minimum(np.minimum(d01, d02), d12)

    # ------------------------------------------------------------------ observation
    def _observe(self) -> np.ndarray:
        """Compute the layer signals at the measured state and build (N, 3, obs_dim) float32."""
        pose, vel = self.sim.measure()
        t = self.sim.t
        s: dict[str, np.ndarray] = {"pose": pose, "velocity": vel, "t": t}
        if self._controller is None:
            x = pose[..., :2].reshape(self.n, 6)
            q = geometry.forward(x, check=False)
            q_des, q_des_dot = self._plan(t)
            s.update(q=q, q_des=q_des, q_des_dot=q_des_dot,
                     q_err=_wrap_err(q_des - q))
        else:
            sig = self._controller.desired_velocities(t, pose)
            s.update(q=sig.q, q_des=sig.q_des, q_des_dot=sig.q_des_dot, q_err=sig.q_err,
                     v_d=sig.v_d, v_d_dot=sig.v_d_dot, v_err=sig.v_d - vel)
            if self.action_layer == "residual":
                s["v_ref_base"] = self._controller.compensator(sig.v_d, sig.v_d_dot, vel, self.dt)
        s["degenerate"] = geometry.degenerate_mask(pose[..., :2].reshape(self.n, 6))
        self.signals = s
        return self._build_obs(s)

    def _build_obs(self, s: dict[str, np.ndarray]) -> np.ndarray:
        """(N, 3, obs_dim) float32, layout in the PettingZoo env's docstring. Written into
        one buffer slice by slice (broadcast on assignment): fewer small-array calls at N = 1."""
        pose = s["pose"]
        out = self._obs_buf
        x_des = geometry.inverse(s["q_des"], check=False).reshape(self.n, 3, 2)
        heading = pose[..., 2]
        c, sn = np.cos(heading), np.sin(heading)
        dx, dy = x_des[..., 0] - pose[..., 0], x_des[..., 1] - pose[..., 1]
        dpsi = (np.pi / 2 - s["q_des"][:, 2])[:, None] - heading
        out[..., 0:6] = (s["q_err"] / _ERR_SCALE)[:, None, :]
        out[..., 6:12] = (s["q_des_dot"] / _QDOT_SCALE)[:, None, :]
        out[..., 12] = c * dx + sn * dy  # own desired-position error in the robot frame
        out[..., 13] = -sn * dx + c * dy
        out[..., 14] = np.sin(dpsi)
        out[..., 15] = np.cos(dpsi)
        out[..., 16:18] = s["velocity"] / self.v_max
        out[..., 18:21] = _ONE_HOT
        out[..., 21:23] = self._prev_action
        if self.action_layer != "velocity":
            out[..., 23:25] = s["v_d"] / self.v_max
            out[..., 25:27] = s["v_d_dot"] / self.acc_scale
            out[..., 27:29] = s["v_err"] / self.v_max
        if self.action_layer == "residual":
            out[..., 29:31] = s["v_ref_base"] / self.ref_max
        return np.clip(out, -OBS_CLIP, OBS_CLIP).astype(np.float32)


def _wrap_err(err: np.ndarray) -> np.ndarray:
    err[:, 2] = geometry.wrap_angle(err[:, 2])
    return err
