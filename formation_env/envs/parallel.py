"""PettingZoo faces: the three robots as agents of a ParallelEnv, and its AEC view."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from formation_env.envs._rendering import RenderMixin, check_render_mode
from formation_env.envs.core import OBS_CLIP, make_core
from formation_env.errors import InputError, ResetNeeded
from formation_env.validation import action_array

__all__ = ["AGENTS", "FormationParallelEnv", "env", "parallel_env"]

AGENTS = ("robot_0", "robot_1", "robot_2")


class FormationParallelEnv(RenderMixin, ParallelEnv):
    """Three (or R) unicycle robots keeping a formation along a planned path (the paper's task).

    ## Description
    A formation of three unicycle-like robots (kinematics eq. 1, velocity-input dynamics
    eq. 8, Pioneer 3-DX parameters) must track a desired centroid pose P_F and shape S_F
    (eqs. 3-5) given by the off-line planning layer. Each robot is an agent; the reward is
    shared. ``action_layer`` chooses where in the paper's multi-layer scheme the agents act
    (see :mod:`formation_env.envs.core`): robot velocity references ("velocity"), replacing the
    dynamic compensation layer ("compensation"), or a residual on top of a baseline
    compensator ("residual", adaptive by default).

    ## Action Space
    Per agent ``Box(-1, 1, (2,), float32)``: normalised [u, w]. "velocity" and
    "compensation": v_ref = a * ref_max, ref_max = [u_max th4, w_max th6] = [0.747 m/s,
    1.879 rad/s] for the default Pioneer (the references that hold its top speeds);
    "residual": v_ref = v_ref_base + a * residual_scale (default [0.2 m/s, 0.5 rad/s]).
    Out-of-range actions are clipped; wrong shapes and NaN/inf raise InputError.

    ## Observation Space
    Per agent ``Box(-10, 10, (D,), float32)``, D = 23 / 29 / 31 (velocity / compensation /
    residual); entries are clipped to +-10:

    | index | quantity | scaling |
    |---|---|---|
    | 0-5 | formation error q_des - q = [xF, yF, psiF, pF, qF, betaF] | / [1 m, 1 m, pi, 1 m, 1 m, pi] |
    | 6-11 | desired formation velocity q_des_dot | / [0.5 m/s, 0.5 m/s, 1 rad/s, 0.5, 0.5, 1] |
    | 12-13 | own desired position minus own position, in the robot's frame | m |
    | 14-15 | sin, cos of (path heading - own heading) | - |
    | 16-17 | own measured velocity [u, w] | / [u_max, w_max] |
    | 18-20 | one-hot robot index | - |
    | 21-22 | own previous action | - |
    | 23-24 | v_d, the control layer's desired velocity (compensation, residual) | / [u_max, w_max] |
    | 25-26 | v_d_dot (backward difference) | / [0.3 m/s^2, 1.745 rad/s^2] |
    | 27-28 | velocity error v_d - v | / [u_max, w_max] |
    | 29-30 | baseline compensator's v_ref (residual only) | / ref_max |

    Positions and velocities are measured (sensor noise per scenario).

    ## R robots
    ``num_robots=R`` (R >= 3; agents ``robot_0`` ... ``robot_{R-1}``): robots 1-3 are the
    paper's triangle, robot k >= 4 holds its place d_k in the triangle's frame
    (``formation_shape``: one shape held, default the regular polygon of 1 m sides, R2 and R3
    a third of the way round, or a schedule of shapes; q has 2R entries). Each
    agent's observation keeps the layout and size above whatever R: entries 0-11 are the
    triangle's (the formation's pose and shape), 12-13 the agent's own position error
    (a follower's: to its place), 18-20 the one-hot of R1-R3, all 0 for a follower. e_S in
    the reward includes the followers' d_k errors; any two robots closer than
    ``collision_distance`` end the episode. Obstacle scenarios and the ``planning`` layer run
    at any R (the on-line planners blend every robot's place towards an R-robot column);
    not for R > 3: tabulated trajectories, ``online_planner="scheduled"`` (ConfigError).

    ## Rewards
    Per agent i and step of Ts = 0.1 s:
    ``-Ts (||e_P|| + ||e_S|| + 0.1 ||v_d,i - v_i|| + 0.01 ||a_i||^2) - 10 [failure]``:
    the formation terms are shared (cooperative), velocity tracking (compensation and
    residual layers) and effort are each robot's own (weights:
    :class:`formation_env.envs.core.RewardWeights`); with the velocity and effort weights at 0
    the return is minus the paper's IAE_P + IAE_S.

    ## Starting State
    Robots at rest on the desired formation at t = 0, heading along the path, plus the
    scenario's random offsets; robot parameters randomised per the scenario.

    ## Episode End
    Termination: two robots closer than ``collision_distance`` (0.3 m), a robot's
    footprint (0.15 m) touching an obstacle (obstacle scenarios), or the formation
    error ||e_P|| + ||e_S|| above ``divergence_error`` (5), or a degenerate (collinear)
    formation, or a non-finite state. With obstacles, every step's infos hold each
    agent's ``constraint_values`` (its footprint radius minus its distance to the nearest
    obstacle, <= 0 satisfied) and ``constraint_violation``, as safe-control-gym's.
    Truncation: ``max_cycles`` steps (default 600 = the paper's 60 s; the scenario's
    duration / dt).

    ## Arguments
    ``parallel_env(scenario="paper", action_layer="velocity", max_cycles=None,
    render_mode=None, **kwargs)``; scenarios: see :data:`formation_env.envs.scenarios.SCENARIOS`
    (also ``reset(options={"scenario": name})``); kwargs go to
    :class:`formation_env.envs.core.FormationCore` (robot, dt, substeps, kappa, residual_base,
    residual_scale, estimate_error, reward, collision_distance, divergence_error,
    noise_method, num_threads, obs_history, online_planner, reactive_planner, obstacle_obs,
    lidar_rays, lidar_range, num_robots, formation_shape).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "name": "formation_v0",
                "is_parallelizable": True, "render_fps": 10}

    def __init__(self, scenario: str = "paper", action_layer: str = "velocity",
                 max_cycles: int | None = None, render_mode: str | None = None,
                 **kwargs: Any) -> None:
        self.core = make_core(1, "parallel_env", scenario=scenario, action_layer=action_layer,
                              max_cycles=max_cycles, **kwargs)
        self.render_mode = check_render_mode(render_mode)
        r = self.core.num_robots
        self.possible_agents = list(AGENTS) if r == 3 else [f"robot_{i}" for i in range(r)]
        self.agents: list[str] = []
        d = self.core.obs_dim
        obs_space = spaces.Box(-OBS_CLIP, OBS_CLIP, (d,), np.float32)
        act_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_spaces = dict.fromkeys(self.possible_agents, obs_space)
        self.action_spaces = dict.fromkeys(self.possible_agents, act_space)
        self.state_space = spaces.Box(-OBS_CLIP, OBS_CLIP, (r * d,), np.float32)
        self._obs = np.zeros((r, d), np.float32)
        self._action = np.zeros((1, r, 2))

    @property
    def max_cycles(self) -> int:
        """Steps before truncation."""
        return self.core.max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        self.core.set_max_cycles(value)

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        self._obs = self.core.reset(seed=seed, options=options)[0]
        self.agents = list(self.possible_agents)
        self._reset_render()
        return dict(zip(self.agents, self._obs, strict=True)), {a: {} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]):
        if not self.agents:
            raise ResetNeeded("step() before reset(); call reset() first" if not self.core.started
                              else "step() on a finished episode; call reset()")
        self.core.advance(self._gather(actions))
        core = self.core
        self._obs = obs = core.obs[0].copy()
        out = core.outputs
        te, tr = bool(out.terminated[0]), bool(out.truncated[0])
        agents = self.agents
        observations = dict(zip(agents, obs, strict=True))
        rewards = dict(zip(agents, out.reward[0].tolist(), strict=True))
        terminations = dict.fromkeys(agents, te)
        truncations = dict.fromkeys(agents, tr)
        if te or tr:
            ep = {k: float(v[0]) for k, v in core.episode_metrics().items()}
            ep.update(collision=bool(out.collision[0]), diverged=bool(out.diverged[0]))
            infos = {a: {"episode_metrics": ep} for a in agents}
            self.agents = []
        else:
            infos = {a: {} for a in agents}
        constraints = core.constraints()
        if constraints is not None:  # safe-control-gym's keys: each robot's own constraint
            values, violation = constraints
            for i, a in enumerate(agents):
                infos[a].update(constraint_values=values[0, i:i + 1].copy(),
                                constraint_violation=int(violation[0]))
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _gather(self, actions: dict[str, np.ndarray]) -> np.ndarray:
        """The agents' actions as (1, R, 2); clear errors for missing or extra agents and
        wrong shapes (NaN/inf: the core). (R = 3, the paper's: an unrolled fast path.)"""
        agents = self.possible_agents
        if len(agents) != 3:
            if not (isinstance(actions, dict) and len(actions) == len(agents)
                    and all(a in actions for a in agents)):
                got = sorted(actions) if isinstance(actions, dict) else type(actions).__name__
                raise InputError(f"actions must be a dict with exactly the keys {agents}, got {got}")
            self._action[0] = [action_array(actions[a], (2,), f"action of {a}") for a in agents]
            return self._action
        try:
            a0, a1, a2 = actions["robot_0"], actions["robot_1"], actions["robot_2"]
        except (KeyError, TypeError):
            a0 = a1 = a2 = None
        if a0 is None or len(actions) != 3:
            got = sorted(actions) if isinstance(actions, dict) else type(actions).__name__
            raise InputError(f"actions must be a dict with exactly the keys {self.possible_agents}, "
                             f"got {got}")
        if not (type(a0) is type(a1) is type(a2) is np.ndarray and a0.shape == a1.shape == a2.shape == (2,)
                and a0.dtype.kind == a1.dtype.kind == a2.dtype.kind == "f"):
            # the slow path: lists, ints, a bad shape or a complex dtype
            a0, a1, a2 = (action_array(actions[a], (2,), f"action of {a}") for a in self.possible_agents)
        self._action[0] = (a0, a1, a2)
        return self._action

    def state(self) -> np.ndarray:
        """Global state: the R agents' observations concatenated, (R D,) float32."""
        return self._obs.reshape(-1).copy()


def parallel_env(**kwargs: Any) -> FormationParallelEnv:
    """The PettingZoo ParallelEnv (see :class:`FormationParallelEnv` for the arguments)."""
    return FormationParallelEnv(**kwargs)


def env(**kwargs: Any):
    """The AEC view of :func:`parallel_env` (PettingZoo's parallel_to_aec conversion)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(**kwargs))
