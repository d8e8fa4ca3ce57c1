"""The batched environment core: N formations, one implementation under every face.

The PettingZoo env, the centralised Gymnasium env and the SB3 VecEnv are thin views over
:class:`FormationCore`; N = 1 for the first two. The core owns the simulator (robot layer),
the planning layer and, for the ``compensation`` and ``residual`` action layers, the
control layer, the J^-1 / K_r^-1 conversion and a compensator under the residual
(:mod:`formation_env.control`, :mod:`formation_env.compensation`). Where the agent acts:
:mod:`formation_env.envs.action_layers`; what it observes:
:mod:`formation_env.envs.observation`.

A step is one compiled call (:func:`formation_env.envs.kernels.env_step`) over the step's
named records (:class:`formation_env.envs.kernels.StepRecords`: configuration, the
simulator's arrays, the plan table, the controller's state (v_d history, theta^), the
signals and outputs), built once and rebuilt only when one of their arrays is replaced
(with ``num_threads`` T > 1: T calls at once, over contiguous formation ranges, same
numbers); the Python here validates, allocates and hands out copies. The faces read the
results through :attr:`FormationCore.obs`, :attr:`FormationCore.outputs` and
:attr:`FormationCore.steps`.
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
from formation_env.envs import observation
from formation_env.envs.action_layers import ACTION_LAYERS
from formation_env.envs.constants import (
    CONTROL,
    CONTROL_POINT_SPEED,
    OBS_CLIP,
    OBS_Q_DES_DOT_SCALE,
    OBS_Q_ERR_SCALE,
    PLANNING,
)
from formation_env.envs.scenarios import Scenario, TrajectoryTask, get_scenario
from formation_env.errors import ConfigError, InputError, ResetNeeded
from formation_env.online import ONLINE_PLANNERS, ReactivePlanner, column_shape
from formation_env.online.constants import AGENT, NO_PLANNER, STATE_SIZE
from formation_env.planning import FormationPlan, PlanTable, ShapeSchedule
from formation_env.robot.params import RobotParams, preset_theta
from formation_env.sim.constants import DEFAULT_NOISE_METHOD
from formation_env.sim.rng import NOISE_METHODS, entropy_seed, formation_keys
from formation_env.sim.simulator import BatchSimulator
from formation_env.validation import action_array, as_finite_array, config_int, config_real

__all__ = ["ACTION_LAYERS", "DEFAULT_KAPPA", "FormationCore", "RewardWeights", "make_core"]

#: Control-layer gains (eq. 6); equal to baselines.paper_config.PaperSettings.kappa.
DEFAULT_KAPPA = (1.3,) * 6


@dataclass(frozen=True)
class RewardWeights:
    """Cooperative reward per step (shared by the three robots):

    r_i = -Ts (pose ||q_err_P|| + shape ||q_err_S|| + velocity ||v_d,i - v_i||
               + effort ||a_i||^2 + deviation (|o| + l) + proximity max(0, 1 - clearance_i / 0.5 m))
         - failure [terminated by collision/divergence]

    for robot i: the formation terms are the team's, the velocity-tracking and effort
    terms the robot's own (credit where it is due: each robot's compensation layer tracks
    its own v_d). With velocity = effort = 0 the return is -(IAE_P + IAE_S), the paper's.
    """

    pose: float = 1.0
    shape: float = 1.0
    velocity: float = 0.1
    effort: float = 0.01
    failure: float = 10.0
    #: the references' change by an on-line planner or a planning-layer agent, per step
    #: Ts deviation (|o| [m] + l): without it a planning agent is free to move the
    #: references anywhere (the formation error is measured against them). 0 without a
    #: planner.
    deviation: float = 0.1
    #: a robot's closeness to an obstacle, per step Ts proximity max(0, 1 - clearance /
    #: PROXIMITY_RANGE) (0.5 m): a dense warning before the failure penalty of a contact
    #: (without it a planning agent's return only told it that it hit something). 0
    #: without obstacles.
    proximity: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):  # finite and >= 0: a NaN weight would poison every return
            object.__setattr__(self, f.name, config_real(getattr(self, f.name), f"RewardWeights.{f.name}",
                                                         low=0.0))

    @classmethod
    def coerce(cls, value: RewardWeights | Mapping[str, float] | None) -> RewardWeights:
        """A RewardWeights from itself, None (the defaults) or a dict of overrides
        ({"velocity": 0.5}, as the ``train`` configs write them)."""
        return coerce_settings(cls, value, "reward", "weight")


def coerce_robot(value: RobotParams | str | Sequence[str | Sequence[float]] | None,
                 num_robots: int | None = None) -> RobotParams:
    """RobotParams from itself, None (the Pioneer default), a preset name ("robulab10"), or
    one entry per robot, each a preset name or its own theta (6 values of eq. 8): a
    heterogeneous formation such as ["pioneer2", "pioneer3dx", (0.3, 0.25, 0, 1, 0, 1)]
    (a = 0.2 m and the Pioneer limits; build a RobotParams for other a or limits).

    ``num_robots`` R (None: the robots ``value`` gives, 3 for None or a name): None and a
    name give R robots alike; a list or a RobotParams must have R entries (ConfigError)."""
    if num_robots is not None:
        num_robots = config_int(num_robots, "num_robots", low=3)
    if value is None or isinstance(value, str):  # (None: RobotParams()'s preset, a and limits)
        params = RobotParams.from_presets(value or "pioneer3dx_laser", num_robots=num_robots)
    elif isinstance(value, RobotParams):
        params = value
    elif isinstance(value, (list, tuple)) and len(value) >= 3:
        rows = [preset_theta(v) if isinstance(v, str) else as_finite_array(v, f"robot[{i}] theta")
                for i, v in enumerate(value)]
        for i, row in enumerate(rows):
            if row.shape != (6,):
                raise ConfigError(f"robot[{i}]: a preset name or 6 theta values, got shape {row.shape}")
        params = RobotParams(theta=np.stack(rows), a=0.2)
    else:
        raise ConfigError(f"robot must be a RobotParams, a preset name or one preset / theta vector per "
                          f"robot (R >= 3), got {type(value).__name__}")
    if num_robots is not None and params.num_robots != num_robots:
        raise ConfigError(f"robot describes {params.num_robots} robots but num_robots is {num_robots}")
    if params.num_robots < 3:
        raise ConfigError(f"a formation needs R >= 3 robots (the leading triangle), robot describes "
                          f"{params.num_robots}")
    return params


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


_KERNELS: Any = None


def _kernels() -> Any:
    """:mod:`formation_env.envs.kernels`, imported at the first step (numba: not at ``import
    formation_env``); a global read afterwards, where a function-level import costs ~0.5 us of
    each ~15 us step at N = 1."""
    global _KERNELS
    if _KERNELS is None:
        from formation_env.envs import kernels

        _KERNELS = kernels
    return _KERNELS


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
        noise_method: the sensor noise's normals, "ziggurat" (default) or "box-muller"
            (~6x costlier: the noisy scenarios' largest cost at large N; the default, and
            so the numbers, up to commit 598ff52).
        num_threads: threads a step runs in (default 1). The formations are split into
            that many contiguous ranges, each stepped by the compiled kernel (which
            releases the GIL) in its own thread, the first in the caller's; the numbers
            are the same as with one thread, bit for bit. Worth it at large N only (a
            thread hand-off costs ~20-50 us; resets and infos stay single-threaded).
        obs_history: H >= 0 past steps of each robot's dynamic fields appended to its
            observation (:func:`formation_env.envs.observation.history_fields`: what it
            measured, did and was asked, e.g. velocity, prev_action, v_d; most recent
            first, zeros before the episode's start), so a memoryless policy sees enough
            of the dynamics to adapt to the robot it drives. Default 0: today's layout.
        online_planner: the on-line planning layer (:data:`formation_env.online.ONLINE_PLANNERS`):
            ``none`` (default: the plan's references), ``scheduled`` (an obstacle scene's
            timed shape change, the paper's remedy) or ``reactive`` (shifts the centroid
            and narrows the shape near obstacles, rate-limited). The ``planning`` action
            layer is the planner itself (``none`` or ``scheduled`` beneath it).
        reactive_planner: :class:`formation_env.online.ReactivePlanner` settings (or a
            dict of overrides): the reactive planner's and the planning layer's offsets,
            limits and margins, the robots' footprint radius for obstacle contact.
        obstacle_obs: K nearest obstacles in each robot's observation, and lidar_rays:
            its lidar rays (range lidar_range [m]), as the block of
            :func:`formation_env.envs.observation.extra_fields`. Default None: K = 4 and 16
            rays at the planning and control layers, none elsewhere.
        num_robots: R >= 3 robots per formation (None: as many as ``robot`` describes, 3 by
            default; R = 3 is the paper's formation, the numbers of earlier versions). For
            R > 3 robots 1-3 are the paper's leading triangle (eqs. 3-5) and robot k >= 4
            holds its place d_k in the triangle's frame (:mod:`formation_env.geometry.cluster`);
            q has 2R entries, e_S includes the d_k errors. The scenario gives the path; the
            shape is ``formation_shape``, held or scheduled (the scenario's own shape
            schedule is the triangle's; the paper's steps break formations of R >= 4 with 1 m
            sides: README, "n robots"). Obstacle scenes run with the
            scene's path and that shape; the on-line planners (``reactive``, the ``planning``
            layer) blend it, followers included, towards the R-robot column
            (:func:`formation_env.online.column_shape`). Not for R > 3: tabulated
            trajectories, ``online_planner="scheduled"`` (the triangle's timetable; ConfigError).
        formation_shape: R > 3: the held shape ``[pF, qF, betaF, d_4, ..., d_R]`` (2R - 3,)
            (e.g. :func:`formation_env.geometry.wedge`), or a schedule of them ``{"times": (M,)
            [s] after each episode's start, "shapes": (M + 1, 2R - 3), "transition": T [s]}``
            (steps for T = 0, the paper's, else smoothsteps of T; the followers' d_k blend with
            the triangle's shape: :class:`formation_env.planning.ClusterPlan`'s rule); None: the
            regular polygon of 1 m sides with R2, R3 a third of the way round
            (:func:`formation_env.geometry.regular_polygon` with ``spread=True``: a
            well-conditioned leading triangle), held. Must be None for R = 3 (the scenario's
            shape schedule).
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
        noise_method: str = DEFAULT_NOISE_METHOD,
        num_threads: int = 1,
        obs_history: int = 0,
        online_planner: str = "none",
        reactive_planner: ReactivePlanner | Mapping[str, Any] | None = None,
        obstacle_obs: int | None = None,
        lidar_rays: int | None = None,
        lidar_range: float = 4.0,
        num_robots: int | None = None,
        formation_shape: object = None,
    ) -> None:
        self.layer = ACTION_LAYERS.resolve(action_layer)  # a ConfigError naming the known ones
        self.online = ONLINE_PLANNERS.resolve(online_planner)
        if self.layer.code == PLANNING and self.online.code != NO_PLANNER:
            raise ConfigError(f"action_layer 'planning' is the on-line planner itself: online_planner must "
                              f"be 'none' or 'scheduled' (the agent then changes the timed schedule's "
                              f"references), got {online_planner!r}")
        self.online_planner = online_planner
        self.reactive_planner = coerce_reactive(reactive_planner)
        #: the step's planner code: the agent's targets at the planning layer
        self._planner_code = AGENT if self.layer.code == PLANNING else self.online.code
        # read-only (properties below): the observation's size and the step's writes follow them
        self._obstacle_obs = (observation.DEFAULT_OBSTACLE_OBS.get(action_layer, 0) if obstacle_obs is None
                              else config_int(obstacle_obs, "obstacle_obs", low=0))
        self._lidar_rays = (observation.DEFAULT_LIDAR_RAYS.get(action_layer, 0) if lidar_rays is None
                            else config_int(lidar_rays, "lidar_rays", low=0))
        self._lidar_range = config_real(lidar_range, "lidar_range", low=0.0, strict=True)
        if not isinstance(residual_base, Compensator):
            COMPENSATORS.resolve(residual_base, "residual_base")  # a ConfigError naming the known ones
        estimate_error = config_real(estimate_error, "estimate_error")
        if not -1.0 < estimate_error < 10.0:
            raise ConfigError(f"estimate_error must be in (-1, 10), got {estimate_error!r}")
        self._scenario = get_scenario(scenario)
        self.action_layer = action_layer
        self.robot = coerce_robot(robot, num_robots)
        #: R, the robots per formation
        self.num_robots = self.robot.num_robots
        self._shapes = cluster_shape(formation_shape, self.num_robots)  # None: R = 3
        self._shape = None if self._shapes is None else self._shapes.initial  # the episodes' start
        if self.num_robots > 3 and self.online.uses_schedule:
            raise ConfigError(f"online_planner {online_planner!r} is the scenes' timed shape change of the "
                              f"triangle; num_robots {self.num_robots} holds its own shape: use 'none', "
                              f"'reactive' or action_layer 'planning'")
        check_robot_count(self._scenario, self.num_robots)
        lim = self.robot.limits
        if not self.layer.has_base and not np.isfinite(self.robot.ref_max).all():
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
        self.ref_max = self.robot.ref_max  # (R, 2) action scale and clip of v_ref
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
        self._controller = self._make_controller() if self.layer.runs_control else None
        self.obs_history = config_int(obs_history, "obs_history", low=0)
        self._extra = observation.extra_fields(action_layer, self.obstacle_obs, self.lidar_rays)
        # what the compiled step writes: the layer's fields, then the obstacle block (if any)
        self.frame_dim = observation.frame_dim(action_layer) + sum(f.size for f in self._extra)
        # the World (obstacles, the planner's state) is needed without a scene too when the
        # agent plans or the obstacle block is observed
        self._needs_world = self.layer.code == PLANNING or bool(self._extra)
        # the history's entries of a frame, and its (N, R, H, k) store (k = their count)
        self._history_index = observation.history_index(action_layer)
        self.obs_dim = self.frame_dim + self.obs_history * self._history_index.size  # entries per robot
        self._plans: PlanTable | None = None
        # (scenario, formations, plan, start poses) of the last reset with a fixed plan
        self._fixed_start: tuple[Scenario, int, FormationPlan, np.ndarray] | None = None
        # a fixed plan's row as the plan table holds it, for the compiled restart (_FixedRow)
        self._fixed_row: _FixedRow | None = None
        # (randomization, robot, as_array(dt), the nominal theta tiled (N, R, 6), dt) for the
        # compiled restarts (both objects are immutable), made again when one is replaced
        self._restart_inputs: tuple[Any, ...] | None = None
        k = _kernels()  # numba: not at import formation_env

        # the obstacles and the on-line planner's state (World): zero-size until a scenario
        # with an obstacle scene is reset, then (N, C, 3) circles and (N, S, 4) walls, grown
        # as a reset needs more rows
        self._world = world_record(self.reactive_planner, NO_PLANNER, 0, 0, 0)
        self._scene_rows = np.zeros(self.n, dtype=bool)  # episodes drawn from an obstacle scene
        self._any_scene = False  # _scene_rows.any(), kept: the faces ask every step (~1.5 us at N = 1)
        n, r = self.n, self.num_robots
        # the followers' places d_k (N, M + 1, 2R - 6) at each of formation_shape's shapes, the
        # Plans record's last field, scheduled with the triangle's shape (its times and transition
        # also here: the followers' numpy evaluation); R = 3: (N, 1, 0)
        shapes = self._shapes
        self._followers = (np.zeros((n, 1, 0)) if shapes is None
                           else np.tile(shapes.shapes[None, :, 3:], (n, 1, 1)))
        self._follower_times = np.zeros((n, 0)) if shapes is None else np.tile(shapes.times, (n, 1))
        self._follower_transition = np.full(n, 0.0 if shapes is None else shapes.transition)
        # the records the step kernel reads and writes (formation_env.envs.kernels): the
        # signals and outputs are written in place, the observation is a new array each step
        self._signals = k.Signals(np.zeros((n, r, 3)), np.zeros((n, r, 2)),
                                  *(np.zeros((n, 2 * r)) for _ in range(4)),  # q, q_des, q_des_dot, q_err
                                  *(np.zeros((n, r, 2)) for _ in range(6)))
        self._outputs = k.Outputs(np.zeros((n, r)), *(np.zeros(n, dtype=bool) for _ in range(5)),
                                  *(np.zeros(n) for _ in range(7)))
        self._make_views()
        self._frame = np.zeros((n, r, self.frame_dim), np.float32)
        self._history = np.zeros((n, r, self.obs_history, self._history_index.size), np.float32)
        self._obs = self._compose()
        self._everyone = np.ones(n, dtype=bool)
        self._config = self._step_config()
        # the StepRecords of the next kernel call, rebuilt (_sync_records) when one of its
        # arrays is replaced: at a reset (plans, v_d history, theta^) or a setting's change
        self._records: Any = None
        self._sources: tuple = ()  # what the records were built from, by identity
        self.num_threads = config_int(num_threads, "num_threads")
        # contiguous formation ranges, one per thread (no more threads than formations)
        bounds = np.linspace(0, n, min(self.num_threads, n) + 1).round().astype(int).tolist()
        self._ranges = tuple(zip(bounds[:-1], bounds[1:], strict=True))
        self._pool: ThreadPoolExecutor | None = None
        if len(self._ranges) > 1:
            self._pool = ThreadPoolExecutor(len(self._ranges) - 1, thread_name_prefix="formation_env")

    def _make_views(self) -> None:
        """The read-only views the accessors hand out (made once: the arrays stay)."""
        self._public_outputs = type(self._outputs)(*(_read_only(a) for a in self._outputs))
        self._public_steps = _read_only(self.sim._ep.step)

    def __getstate__(self) -> dict[str, Any]:
        # a pickle (SuperSuit's copies, SubprocVecEnv) would turn the views into copies and
        # cannot hold the structref: both are made again from the unpickled arrays
        state = self.__dict__.copy()
        for key in ("_public_outputs", "_public_steps", "_records", "_sources"):
            del state[key]
        state["_restart_inputs"] = None  # (a cache, N x R x 6: made again at the next restart)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._make_views()
        self._records, self._sources = None, ()

    def _step_config(self) -> Any:
        """The kernel's StepConfig record from the configuration."""
        k = _kernels()
        w = self.reward_weights
        r = self.sim.randomization  # the kernel draws the sensor noise itself
        noise = NOISE_METHODS.index(self.sim.noise_method) + 1 if r.has_noise else k.NO_NOISE
        return k.StepConfig(
            dt=self.dt, w_pose=w.pose, w_shape=w.shape, w_velocity=w.velocity, w_effort=w.effort,
            w_failure=w.failure, collision=self.collision_distance, divergence=self.divergence_error,
            max_cycles=self.max_cycles, layer=self.layer.code, control=int(self.layer.runs_control),
            base=int(self.layer.has_base and self.layer.code != CONTROL), substeps=self.sim.substeps,
            obs_clip=OBS_CLIP,
            noise=noise, residual_scale=self.residual_scale.copy(), inv_v_max=1.0 / self.v_max,
            inv_acc_scale=1.0 / self.acc_scale, inv_err_scale=1.0 / np.array(OBS_Q_ERR_SCALE),
            inv_qdot_scale=1.0 / np.array(OBS_Q_DES_DOT_SCALE),
            noise_std=np.array([*r.pose_noise, *r.vel_noise], np.float64), w_deviation=w.deviation,
            w_proximity=w.proximity,
            point_speed=CONTROL_POINT_SPEED, obs_extra=self._extra[0].offset if self._extra else -1,
            obs_k=self.obstacle_obs, obs_lidar=self.lidar_rays, lidar_range=self.lidar_range,
            lidar_angles=np.arange(self.lidar_rays) * (2.0 * np.pi / max(self.lidar_rays, 1)))

    obstacle_obs = property(lambda self: self._obstacle_obs,
                            doc="K nearest obstacles in each robot's observation (read-only: fixes obs_dim)")
    lidar_rays = property(lambda self: self._lidar_rays,
                          doc="lidar rays per robot (read-only: fixes obs_dim)")
    lidar_range = property(lambda self: self._lidar_range, doc="the lidar's range [m] (read-only)")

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
        self._config = self._step_config()
        self._records = None  # rebuilt before the next kernel call

    def _make_controller(self):
        from formation_env.control.multilayer import MultiLayerController

        if isinstance(self.residual_base, Compensator):
            base = compiled_compensator(self.residual_base, self.n, self.num_robots)
        else:
            base = make_compensator(self.residual_base, (1.0 + self.estimate_error) * self.robot.theta)
        return MultiLayerController.for_robot(self._plan_at, self.kappa, base, self.robot, self.dt)

    def _plan_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q_des, q_des_dot (N, 2R) at t (N,) [s]: the plan, then (R > 3) the followers' d_k."""
        q, rate = self._plan(t)
        if self.num_robots == 3:
            return q, rate
        d, d_rate = self._followers_at(np.broadcast_to(np.asarray(t, dtype=np.float64), (self.n,)))
        return np.concatenate([q, d], axis=1), np.concatenate([rate, d_rate], axis=1)

    def _followers_at(self, t: np.ndarray, rows: np.ndarray | slice = slice(None)
                      ) -> tuple[np.ndarray, np.ndarray]:
        """The followers' d_k and rates (m, 2R - 6) [m, m/s] of formations ``rows`` at times t
        (m,) [s] (formation_shape's schedule; the step kernel's blend, compiled once)."""
        from formation_env.planning.kernels import blend_batch

        t = np.ascontiguousarray(t, dtype=np.float64)
        f = self._followers.shape[2]
        d, rate = np.empty((t.shape[0], f)), np.empty((t.shape[0], f))
        times, values, transition = (np.ascontiguousarray(a[rows]) for a in (
            self._follower_times, self._followers, self._follower_transition))
        blend_batch(times, values, transition, t, d, rate)
        return d, rate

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
        check_robot_count(new, self.num_robots)
        self._scenario = new
        self.sim.randomization = new.randomization
        self._max_cycles = self._resolve_max_cycles(self._max_cycles_arg, new)
        self._config = self._step_config()
        self._records = None  # rebuilt before the next kernel call

    @property
    def started(self) -> bool:
        """True once reset() has run (step() needs it)."""
        return self._plans is not None

    def reset(self, seed: int | None = None, indices: np.ndarray | None = None,
              options: dict[str, Any] | None = None) -> np.ndarray:
        """Start new episodes (all formations, or ``indices``); returns obs (N, R, obs_dim).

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
        scen = scenario or self._scenario
        scene = None
        if first or seed is not None or scenario is not None \
                or not self._restart_compiled(idx, full=indices is None):
            scene = self._start_episodes(idx, keys, episodes, scen, scenario, seed is None and not first,
                                         indices is None)
            self._signals.prev_action[idx] = 0.0
            for name in _RUNNING_INDEXES:
                getattr(self._outputs, name)[idx] = 0.0
        if self.layer.code == CONTROL:  # the agent's v_d and its compensator's v_ref: none yet
            self._signals.v_d[idx] = 0.0
            self._signals.v_d_dot[idx] = 0.0
            self._signals.v_ref_base[idx] = 0.0
        self._reset_world(idx, scene, indices is None)
        if self._controller is not None:  # (after the first reset, in place: the records stay valid)
            self._controller.reset(self.n, None if first else idx)
        self._sync_records()
        if indices is None:
            active = self._everyone
        else:
            active = np.zeros(self.n, dtype=bool)
            active[idx] = True
        if indices is None:
            self._frame = np.empty_like(self._frame)  # never write into an array handed out
        self._run_kernel(False, active, self._signals.prev_action)  # (the action is not read)
        if self.obs_history:
            self._history[idx] = 0.0  # nothing before the episode's start
            if indices is None:
                self._obs = self._compose()
            else:  # into the current array, as the step's other rows are
                self._obs[idx] = self._compose(idx)
        else:
            self._obs = self._frame

    def _start_episodes(self, idx: np.ndarray, keys: np.ndarray, episodes: np.ndarray, scen: Scenario,
                        switch_to: Scenario | None, next_episode: bool, full: bool) -> Any:
        """The plans, robots and simulator episodes of formations idx (keys, episodes: the
        new episodes' counters; scen: their scenario, made the core's own first if it is
        ``switch_to``; ``next_episode``: the simulator continues each formation's stream,
        else it is seeded with keys). Returns the scene (None: no obstacles)."""
        if switch_to is not None:  # (the core's own scenario was checked when it was set)
            check_robot_count(switch_to, self.num_robots)
        scene = scen.make_scene(keys, episodes, dt=self.dt)  # None: no obstacles
        fixed = self._fixed_start
        if scene is None and fixed is not None and fixed[0] is scen and fixed[1] == idx.size:
            new_plan, pose0 = fixed[2:]  # a fixed plan: its last episodes' start again
        elif scene is None:
            new_plan = scen.make_plan(keys, episodes, dt=self.dt)  # on our grid
        else:
            new_plan = scene.plan  # the scene's off-line plan, or with its timed shape change:
            if self.online.uses_schedule:
                new_plan = FormationPlan(new_plan.path, scene.schedule, new_plan.family)
        if self._shape is not None and (fixed is None or new_plan is not fixed[2]):
            # R > 3: the scenario's path, the held R-robot shape
            if new_plan.tables is not None:
                raise ConfigError(f"a tabulated trajectory (scenario {scen.name!r}) gives the triangle's "
                                  f"shape only: num_robots {self.num_robots} needs an analytic plan")
            sh = self._shapes
            new_plan = FormationPlan(new_plan.path, ShapeSchedule.tile(sh.times, sh.shapes[:, :3], idx.size,
                                                                        sh.transition), new_plan.family)
        if switch_to is not None:  # after every check that may raise: a rejected reset changes nothing
            self.set_scenario(switch_to)
        if full and (self._plans is None or not self._plans.fits(new_plan)):
            self._plans = PlanTable(new_plan)
        else:  # (a full reset of the same layout in place: the step's records stay valid)
            self._plans.write(idx, new_plan)
        fixed_plan = scene is None and _is_fixed_plan(scen)  # the same plan every episode
        if fixed is None or new_plan is not fixed[2]:
            q0, _ = new_plan(0.0)
            r = self.num_robots
            if r > 3:
                q0 = np.concatenate([q0, self._followers_at(np.zeros(idx.size), idx)[0]], axis=1)
            x0 = geometry.inverse_n(q0, check=False).reshape(-1, r, 2)  # shapes checked by the plan
            heading = (np.pi / 2 - q0[:, 2])[:, None] * np.ones((1, r))  # along the path
            pose0 = np.concatenate([x0, heading[..., None]], axis=-1)
            if fixed_plan:
                # a fixed plan (make_plan: the same immutable FormationPlan per formation, every
                # episode) starts every episode alike: ~60 us of an N = 1 reset saved after the first
                self._fixed_start = (scen, idx.size, new_plan, pose0)
        row = self._fixed_row  # (a fixed plan's row is the same while the table's widths are)
        if not (row is not None and row.scenario is scen and row.widths == self._plans.widths):
            self._fixed_row = (_FixedRow.of(scen, self._plans, idx, new_plan, pose0)
                               if fixed_plan else None)
        if next_episode:
            self.sim.reset(pose0, indices=idx)
        else:
            self.sim.reset(pose0, seed=keys, indices=idx)
        return scene

    def _restart_compiled(self, idx: np.ndarray, full: bool = False) -> bool:
        """:meth:`_start_episodes` (next episodes), the last actions and running indexes of a
        reset in one compiled call (:func:`formation_env.envs.kernels.restart_random`: the
        same numbers) where it applies: a random-plan scenario without obstacles whose plans
        fit the plan table as drawn (certified keywords, no trajectory table; for a ``full``
        reset, exactly: the numpy path would make the table anew, unpadded). Returns False,
        with nothing changed, where it does not."""
        scen, plans = self._scenario, self._plans
        if scen.scene is not None or plans.table_slots or idx.size == 0:
            return False
        if not scen.is_random_plan:
            return self._restart_fixed(idx, full)
        if self.sim.num_robots != 3:  # (the kernel places the paper's triangle)
            return False
        spec = scen._random_spec
        terms, switches = plans.arrays[2].shape[3], plans.arrays[3].shape[1]
        if not (spec.path_certified and spec.shape_certified) or spec.num_terms > terms \
                or spec.num_switches > switches:
            return False
        if full and (spec.num_terms != terms or spec.num_switches != switches):
            return False
        k = _kernels()
        rand, nominal = self._next_nominal(idx)
        family = np.empty(idx.size, np.int64)
        done = k.restart_random(idx, self._records, spec.draw_lanes, spec.draw_step, spec.num_terms,
                                spec.num_switches, spec.codes, spec.constants, spec.transition, rand,
                                nominal, family)
        return done == k.RESTARTED and self._restarted(idx, spec.family_names[family])

    def _restart_fixed(self, idx: np.ndarray, full: bool) -> bool:
        """:meth:`_restart_compiled` for a fixed plan (:func:`formation_env.envs.kernels.restart_fixed`):
        where the last numpy reset of this scenario left its row (_FixedRow) and the plan table
        still has its widths (for a ``full`` reset, the plan's own: the numpy path would
        make the table anew)."""
        row, plans = self._fixed_row, self._plans
        if row is None or row.scenario is not self._scenario or (full and not row.exact) \
                or row.widths != plans.widths:
            return False
        k = _kernels()
        rand, nominal = self._next_nominal(idx)
        done = k.restart_fixed(idx, self._records, *row.arrays, rand, nominal)
        return done == k.RESTARTED and self._restarted(idx, row.family)

    def _next_nominal(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The compiled restarts' randomization array and the next episodes' nominal theta
        (m, R, 6) (a robot set's, drawn from the counters, or the robot's), the records synced."""
        sim = self.sim
        ep, rand = sim._ep, sim.randomization
        self._sync_records()
        cached = self._restart_inputs
        if cached is None or cached[0] is not rand or cached[1] is not sim.robot or cached[4] != sim.dt:
            # the robot's theta tiled over every formation: the first m rows are the nominal of
            # m resets without robot sets (C-contiguous float64: one compiled signature)
            tile = np.array(np.broadcast_to(sim.robot.theta, (self.n, *sim.robot.theta.shape[-2:])),
                            dtype=np.float64, order="C")
            cached = self._restart_inputs = (rand, sim.robot, rand.as_array(sim.dt), tile, sim.dt)
        if rand.robot_sets:  # the robots of the next episodes (drawn from their counters)
            nominal = rand.robot_theta(ep.seed[idx], ep.episode[idx] + np.uint64(1), sim.num_robots)
            return cached[2], np.array(nominal, dtype=np.float64, order="C")
        return cached[2], cached[3][:idx.size]

    def _restarted(self, idx: np.ndarray, family: Any) -> bool:
        """The Python side of a compiled restart of formations idx: their plans' family
        names, the plan table's cached plan dropped, the simulator's payload flag."""
        self._plans.family[idx] = family
        self._plans._plan = None
        self.sim._after_start()
        return True

    def _reset_world(self, idx: np.ndarray, scene: Any, full: bool) -> None:
        """The World rows idx for a new episode: the scene's obstacles (none: zero rows),
        the planner's state and the obstacle outputs zeroed. A full reset without a scene
        drops the arrays (zero-size: the step does no obstacle work)."""
        self._scene_rows[idx] = scene is not None
        self._any_scene = bool(self._scene_rows.any())
        world = self._world
        if scene is None and not self._needs_world and (full or world.counts.shape[0] == 0):
            if world.counts.shape[0] != 0:
                self._world = world_record(self.reactive_planner, NO_PLANNER, 0, 0, 0)
            return
        obstacles = [] if scene is None else scene.obstacles
        circles = max([o.circles.shape[0] for o in obstacles] + [world.circles.shape[1]])
        walls = max([o.segments.shape[0] for o in obstacles] + [world.segments.shape[1]])
        n = self.n
        if world.counts.shape[0] == 0 or full or circles > world.circles.shape[1] \
                or walls > world.segments.shape[1]:
            old = world
            world = world_record(self.reactive_planner, self._planner_code, n, circles, walls,
                                 self.num_robots, self._shape)
            if old.counts.shape[0] != 0 and not full:  # keep the other formations' rows
                world.circles[:, :old.circles.shape[1]] = old.circles
                world.segments[:, :old.segments.shape[1]] = old.segments
                for name in ("counts", "base_shape", "state", "clearance", "hit", *_WORLD_INDEXES):
                    getattr(world, name)[:] = getattr(old, name)
            self._world = world
        world.counts[idx] = 0
        world.base_shape[idx] = np.nan
        if scene is not None:
            for i, obs in zip(idx, obstacles, strict=True):
                world.circles[i, :obs.circles.shape[0]] = obs.circles
                world.segments[i, :obs.segments.shape[0]] = obs.segments
                world.counts[i] = (obs.circles.shape[0], obs.segments.shape[0])
            # the off-line shape deviation_S is measured from (R > 3: the step compares with the
            # plan's shape at each time; this only marks the rows that have one)
            world.base_shape[idx] = scene.plan.shape.shapes[:, 0] if self._shapes is None else self._shape[:3]
        world.state[idx] = 0.0
        world.clearance[idx] = np.inf
        world.hit[idx] = False
        world.min_clearance[idx] = np.inf
        for name in _WORLD_INDEXES[1:]:
            getattr(world, name)[idx] = 0.0

    # ------------------------------------------------------------------ step
    def step(self, action: object) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Advance all formations; returns (obs (N, R, D), reward (N, R) per robot,
        terminated (N,), truncated (N,), info).

        ``action``: (N, R, 2) normalised [u, w] per robot; clipped to [-1, 1] and mapped to
        v_ref as the module docstring says. Wrong shape or NaN/inf raise InputError (and
        nothing is advanced).
        """
        self.advance(action)
        out = self._outputs
        info = {"collision": out.collision.copy(), "diverged": out.diverged.copy(), "t": self.sim.t}
        return self._obs.copy(), out.reward.copy(), out.terminated.copy(), out.truncated.copy(), info

    def advance(self, action: object) -> None:
        """:meth:`step` without building its return values: the results are in :attr:`obs`
        (N, R, D), a new array each step, and in :attr:`outputs` (reward, terminated,
        truncated, ..., valid until the next step)."""
        if self._plans is None:
            raise ResetNeeded("step() before reset(); call reset() first")
        arr = action_array(action, (self.n, self.num_robots, 2), "action", "(formations, robots, [u, w])")
        # checked here, before the payload events and the kernel change anything
        if not _kernels().all_finite(arr.reshape(-1)):
            raise InputError("action contains NaN or inf")
        # (the kernel applies the payload events due, before it integrates)
        # a fresh observation array each step (cheaper than filling one buffer and copying
        # it out); a partial reset afterwards writes its rows into this same array
        previous = self._frame
        self._frame = np.empty_like(previous)
        self._run_kernel(True, self._everyone, arr)
        if self.obs_history:  # shift in the last step's frame: a new array, like the frame
            self._history = np.concatenate([previous[:, :, None, self._history_index],
                                            self._history[:, :, :-1]], axis=2)
            self._obs = self._compose()
        else:
            self._obs = self._frame

    def _compose(self, idx: np.ndarray | slice = slice(None)) -> np.ndarray:
        """The observation rows idx: each robot's frame, then its history (obs_history
        steps of history_fields, most recent first)."""
        if not self.obs_history:
            return self._frame[idx]
        h = self._history[idx]
        return np.concatenate([self._frame[idx], h.reshape(*h.shape[:2], -1)], axis=-1)

    def _sync_records(self) -> None:
        """Rebuild the kernel's records if one of their arrays was replaced since (a full
        reset replaces the plan table, the v_d history and theta^; a partial one may grow
        the plan table); a check by identity, ~5 us, otherwise (a rebuild: ~0.2 ms)."""
        k = _kernels()
        c = self._controller
        sim, ep = self.sim, self.sim._ep
        # every array a record holds, by identity: a replaced one (not only those we know
        # to be replaced today) rebuilds the records rather than leave the step a stale one
        sources = (self._config, self._world, self._plans.arrays, sim._coef,
                   None if c is None else c.differentiator.previous,
                   c.compensator.kernel_args() if self.layer.has_base else None,
                   sim._state, sim._trig, sim._ref_max, sim._a, sim._limits, ep.step, ep.delta, ep.seed,
                   ep.episode, ep.theta, ep.payload_at, ep.payload_factor)
        if self._records is not None and len(sources) == len(self._sources) \
                and all(a is b for a, b in zip(sources, self._sources, strict=True)):
            return
        config, world, plans, coef, prev_v_d, comp = sources[:6]
        # a and ref_max are constants (never written); at N = 1 the simulator's are read-only
        # broadcasts, another numba type: the kernel gets writeable copies (one compiled step)
        robots = k.Robots(sim._state, sim._trig, ep.step, _writeable(sim._ref_max), ep.delta, coef,
                          _writeable(sim._a), _writeable(sim._limits), ep.seed, ep.episode, ep.theta,
                          ep.payload_at, ep.payload_factor)
        control = k.no_control() if c is None else k.Control(
            *c.control.entry_gains(self.num_robots), np.array(c.differentiator.clip, dtype=np.float64),
            prev_v_d)
        compensation = k.no_compensation() if comp is None else k.Compensation(*comp)
        if self._shapes is not None and self._followers.shape[1] != plans[3].shape[1] + 1:  # (never)
            raise RuntimeError(f"the plan table has {plans[3].shape[1]} shape switches, formation_shape "
                               f"{self._shapes.num_switches}: the followers' schedule would be misread")
        self._records = k.StepRecords(config, robots, k.Plans(*plans, self._followers), control, compensation,
                                      self._signals, self._outputs, world)
        self._sources = sources

    def _run_kernel(self, stepping: bool, active: np.ndarray, action: np.ndarray) -> None:
        k = _kernels()
        if self._records is None:  # a setting changed since the last reset
            self._sync_records()
        args = (stepping, active, action, self._frame, self._records)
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
            self._plan(self.sim.t)

    def close(self) -> None:
        """Stop the step threads (num_threads > 1); the core still works afterwards, in one
        thread. Idle threads also end when the core is garbage collected."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    # ------------------------------------------------------------------ results
    @property
    def theta_hat(self) -> np.ndarray | None:
        """The estimates (N, R, 6) of eq. 8's theta of the compensator under the action
        (compensation adapted by eqs. 9-10 up to the last step), or None: no compensator
        with a model under this layer. A copy."""
        if not self.layer.has_base:
            return None
        return self._controller.compensator.theta_hat

    @property
    def obs(self) -> np.ndarray:
        """(N, R, D) float32 observation of the last step or reset: a new array each step
        (the caller may keep it; a partial reset writes its rows into the current one)."""
        return self._obs

    @property
    def outputs(self) -> Any:
        """The last step's results, read-only views valid until the next step
        (:class:`formation_env.envs.kernels.Outputs`): reward (N, R); terminated, truncated,
        collision, diverged, degenerate (N,) bool; the running indexes iae_p, iae_s, itae_p,
        itae_s, sse_p, sse_s, effort (N,) (see :meth:`episode_metrics`)."""
        return self._public_outputs

    @property
    def steps(self) -> np.ndarray:
        """(N,) int64 steps since each formation's reset (a read-only view)."""
        return self._public_steps

    @property
    def records(self) -> Any:
        """The compiled step's :class:`formation_env.envs.kernels.StepRecords` (None before
        the first reset): its config, robots, plans, control, compensation, signals and
        outputs records (the kernel's own arrays: read, do not write)."""
        if self._records is None and self._plans is not None:
            self._sync_records()
        return self._records

    @property
    def plan(self) -> FormationPlan | None:
        """The formations' current plans (None before the first reset)."""
        return self._plan

    def max_cycles_for(self, scenario: str | Scenario) -> int:
        """The truncation length an episode of ``scenario`` would get (the max_cycles given,
        else that scenario's duration / dt)."""
        return self._resolve_max_cycles(self._max_cycles_arg, get_scenario(scenario))

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """The layers' signals at the last observation (views of the kernel's buffers, valid
        until the next step): t (N,), measured pose (N, R, 3) and velocity (N, R, 2), q,
        q_des, q_des_dot, q_err (N, 2R), degenerate (N,), v_ref (N, R, 2) the references of
        the last step (after a reset: those of the episode before); compensation and residual
        layers: v_d, v_d_dot, v_err (N, R, 2); residual: v_ref_base (the baseline's)."""
        if self._plans is None:
            return {}
        sig = self._signals
        s = {"t": self.sim.t, "pose": sig.pose, "velocity": sig.velocity, "q": sig.q, "q_des": sig.q_des,
             "q_des_dot": sig.q_des_dot, "q_err": sig.q_err, "degenerate": self._outputs.degenerate,
             "v_ref": sig.v_ref}
        if self.layer.runs_control:
            s.update(v_d=sig.v_d, v_d_dot=sig.v_d_dot, v_err=sig.v_err)
        if self.layer.has_base:
            s["v_ref_base"] = sig.v_ref_base
        return s

    def episode_metrics(self, indices: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Running indexes of the current episodes, (N,) or (len(indices),): IAE/ITAE of P_F
        and S_F (Table I's, sum Ts ||e|| and sum t Ts ||e||), RMSE_P/RMSE_S = sqrt(mean
        ||e||^2) and effort = sum Ts mean_i ||v_ref_i||^2 [(m/s)^2 s + (rad/s)^2 s]."""
        sel = slice(None) if indices is None else np.asarray(indices)
        out = self._outputs
        duration = np.maximum(self.sim._ep.step[sel] * self.dt, self.dt)
        metrics = {"IAE_P": out.iae_p[sel].copy(), "IAE_S": out.iae_s[sel].copy(),
                   "ITAE_P": out.itae_p[sel].copy(), "ITAE_S": out.itae_s[sel].copy(),
                   "RMSE_P": np.sqrt(out.sse_p[sel] / duration), "RMSE_S": np.sqrt(out.sse_s[sel] / duration),
                   "effort": out.effort[sel].copy()}
        if self.has_obstacles:
            metrics.update(self.obstacle_metrics(indices))
        return metrics

    @property
    def has_obstacles(self) -> bool:
        """True while some formation's episode comes from a scenario with obstacles (then
        constraint infos and obstacle metrics are reported, for every formation)."""
        return self._any_scene

    def obstacle_metrics(self, indices: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The obstacle indexes of the current episodes, (N,) or (len(indices),):
        obstacle_collision (a robot touched one: the episode ended), min_clearance [m] (the
        closest any robot's footprint came; inf: no obstacle), region_time [s] (the plan's
        centroid within ReactivePlanner.region of an obstacle), IAE_P_region / IAE_S_region
        (the IAE inside it; IAE - these: outside), deviation_P (sum Ts |o| [m s], the
        references' centroid off the plan) and deviation_S (sum Ts ||S_ref - S_plan||; NaN
        for an episode without an obstacle scene, whose plan's shape may change by itself)."""
        sel = slice(None) if indices is None else np.asarray(indices)
        w = self._world
        return {"obstacle_collision": w.hit[sel].astype(float), "min_clearance": w.min_clearance[sel].copy(),
                "region_time": w.region_time[sel].copy(), "IAE_P_region": w.iae_p_region[sel].copy(),
                "IAE_S_region": w.iae_s_region[sel].copy(), "deviation_P": w.deviation_p[sel].copy(),
                # NaN where the episode has no constant off-line shape to compare with (no scene)
                "deviation_S": np.where(np.isnan(w.base_shape[sel, 0]), np.nan, w.deviation_s[sel])}

    def constraints(self) -> tuple[np.ndarray, np.ndarray] | None:
        """safe-control-gym's per-step constraint information, or None without obstacles:
        (values (N, R): each robot's radius minus its distance to the nearest obstacle [m],
        <= 0 satisfied, -inf for a formation without obstacles; violation (N,) bool: some
        value > 0). New arrays each call."""
        if not self.has_obstacles:
            return None
        w = self._world
        return -w.clearance, w.hit.copy()

    @property
    def obstacles(self) -> list:
        """The obstacles of each formation's current episode (a list of
        :class:`formation_env.obstacles.Obstacles`, empty ones without a scene)."""
        from formation_env.obstacles import Obstacles

        w = self._world
        if not self.has_obstacles:
            return [Obstacles() for _ in range(self.n)]
        return [Obstacles(w.circles[n, :w.counts[n, 0]], w.segments[n, :w.counts[n, 1]])
                for n in range(self.n)]


def compiled_compensator(comp: Compensator, num_formations: int, num_robots: int = 3) -> Compensator:
    """A copy of ``comp`` for the compiled step, reset for ``num_formations``; ConfigError
    if the step cannot run it as it is: estimates for another robot count than
    ``num_robots``, no compiled form, or a subclass whose own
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
    if args[1].shape[1] not in (0, num_robots):  # (0: a placeholder never read)
        raise ConfigError(f"residual_base {name} has estimates for {args[1].shape[1]} robots, the "
                          f"formation has {num_robots} (build it with num_robots={num_robots} or one "
                          f"theta row per robot)")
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


#: the Outputs fields that accumulate over an episode (zeroed at its reset)
_RUNNING_INDEXES = ("iae_p", "iae_s", "itae_p", "itae_s", "sse_p", "sse_s", "effort")
#: the World's (min_clearance starts at inf, the others at 0)
_WORLD_INDEXES = ("min_clearance", "deviation_p", "deviation_s", "region_time", "iae_p_region",
                  "iae_s_region")


def _is_fixed_plan(scenario: Scenario) -> bool:
    """True if ``scenario``'s make_plan gives every formation, every episode, the same immutable
    analytic FormationPlan (a named or given plan, Scenario's own make_plan; no obstacles
    checked by the caller)."""
    return (not scenario.is_random_plan and isinstance(scenario.plan, (str, FormationPlan))
            and type(scenario).make_plan is Scenario.make_plan)


@dataclass(frozen=True)
class _FixedRow:
    """A fixed plan's row as the plan table holds it after a numpy reset (padded to its
    widths) and its robots' nominal start pose (R, 3): what
    :func:`formation_env.envs.kernels.restart_fixed` writes for the next resets of
    ``scenario``. exact: the widths are the plan's own (a full reset may use it)."""

    scenario: Scenario
    arrays: tuple[Any, ...]  # offset (2,), velocity (2,), terms (3, 2, K), times, shapes, transition, pose0
    widths: tuple[int, int]  # (K path terms, M shape switches)
    family: Any
    exact: bool

    @classmethod
    def of(cls, scenario: Scenario, plans: PlanTable, idx: np.ndarray, plan: FormationPlan,
           pose0: np.ndarray) -> _FixedRow | None:
        """The row of formations idx just written with ``plan`` (None if the rows or start
        poses differ between formations, or the plan has a trajectory table: no template)."""
        if plan.tables is not None or plans.table_slots or idx.size == 0:
            return None
        offset, velocity, terms, times, shapes, transition = plans.arrays[:6]
        rows = (offset[idx], velocity[idx], np.moveaxis(terms[:, idx], 1, 0), times[idx], shapes[idx],
                transition[idx], pose0)  # formations first
        if not all((a == a[:1]).all() for a in rows):
            return None
        first = [np.array(a[0]) for a in rows]
        widths = plans.widths
        exact = widths == (plan.path.num_terms, plan.shape.num_switches)
        arrays = (*first[:5], float(first[5]), np.ascontiguousarray(first[6], dtype=np.float64))
        return cls(scenario, arrays, widths, plans.family[idx[0]], exact)


@dataclass(frozen=True)
class ClusterShapes:
    """The R-robot shapes an env of R > 3 robots holds or switches (``formation_shape``):
    shapes (M + 1, 2R - 3) = [pF, qF, betaF, d_4, ..., d_R] switched at times (M,) [s] after
    each episode's start, steps (transition 0, the paper's) or smoothsteps of transition [s]
    (ShapeSchedule's rules; the followers' d_k blend with the triangle's shape). Read-only."""

    times: np.ndarray
    shapes: np.ndarray
    transition: float

    @property
    def initial(self) -> np.ndarray:
        """(2R - 3,) the shape each episode starts in."""
        return self.shapes[0]

    @property
    def num_switches(self) -> int:
        return self.times.shape[0]


def cluster_shape(value: object, num_robots: int) -> ClusterShapes | None:
    """The R-robot shapes of ``formation_shape``: None (the regular polygon of 1 m sides,
    spread, held), one shape [pF, qF, betaF, d_4, ..., d_R] (2R - 3,) held, or a schedule
    {"times": (M,) [s], "shapes": (M + 1, 2R - 3), "transition": [s] (default 0)}; None for
    R = 3. ConfigError for a wrong length, a degenerate triangle, coinciding robots at a
    held shape (ClusterPlan's checks), unsorted times or an unknown key."""
    if num_robots == 3:
        if value is not None:
            raise ConfigError("formation_shape is for num_robots > 3 (the paper's triangle follows the "
                              "scenario's shape schedule)")
        return None
    from formation_env.planning import ClusterPlan, paper_plan

    width = 2 * num_robots - 3
    times, transition = np.zeros(0), 0.0
    if value is None:  # 1 m sides (circumradius 0.5 / sin(pi / R)), a well-conditioned triangle
        value = geometry.regular_polygon(num_robots, 0.5 / np.sin(np.pi / num_robots), spread=True)
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - {"times", "shapes", "transition"})
        if unknown or "shapes" not in value:
            raise ConfigError(f"formation_shape as a schedule takes the keys times, shapes, transition "
                              f"(shapes required), got {sorted(value)}")
        times = as_finite_array(value.get("times", []), "formation_shape times").reshape(-1)
        transition = config_real(value.get("transition", 0.0), "formation_shape transition", low=0.0)
        shapes = as_finite_array(value["shapes"], "formation_shape shapes")
        if shapes.ndim != 2 or shapes.shape != (times.shape[0] + 1, width):
            raise ConfigError(f"formation_shape shapes must be {times.shape[0] + 1} rows (one more than the "
                              f"times) of [pF, qF, betaF, d_4 ... d_R] ({width} values for {num_robots} "
                              f"robots), got shape {shapes.shape}")
        if np.any(np.diff(times) < 0):
            raise ConfigError(f"formation_shape times must be sorted, got {times.tolist()}")
    else:
        shapes = as_finite_array(value, "formation_shape")
        if shapes.shape != (width,):
            raise ConfigError(f"formation_shape must be [pF, qF, betaF, d_4 ... d_R] "
                              f"({width} values for {num_robots} robots), got shape {shapes.shape}")
        shapes = shapes[None]
    for row in shapes:
        if not (row[0] > 0 and row[1] > 0 and 0 < row[2] < np.pi):
            raise ConfigError(f"formation_shape: the leading triangle needs pF, qF > 0 and 0 < betaF < pi, "
                              f"got {row[:3].tolist()}")
    # the robots' spacing at every held shape (a ConfigError naming two), the schedule's rules
    ClusterPlan.scheduled(paper_plan(1), times, shapes, transition)
    times, shapes = times.copy(), shapes.copy()
    for a in (times, shapes):
        a.setflags(write=False)
    return ClusterShapes(times, shapes, transition)


def check_robot_count(scenario: Scenario, num_robots: int) -> None:
    """ConfigError if ``scenario`` cannot be run with R robots: robot sets of another count
    (any R), and for R > 3 tabulated trajectories (a reset would refuse them; a scenario set
    now must not fail at every later auto-reset). Obstacle scenes run at any R: the scene's
    path with the R-robot shape the env holds."""
    scenario.randomization.robot_table(num_robots)  # robot sets name 1 or R robots each
    if num_robots == 3:
        return
    plan = scenario.plan
    if isinstance(plan, TrajectoryTask) or (isinstance(plan, FormationPlan) and plan.tables is not None):
        raise ConfigError(f"scenario {scenario.name!r} is a tabulated trajectory of the triangle's shape "
                          f"only: num_robots {num_robots} needs an analytic plan")


def world_record(settings: ReactivePlanner, planner: int, n: int, circles: int, walls: int,
                 robots: int = 3, held: np.ndarray | None = None) -> Any:
    """The compiled step's World record: ``settings``, the planner's code, room for n
    formations (of ``robots`` robots) and their ``circles`` circles and ``walls`` walls (none
    valid yet: counts 0), the column the planners narrow to (2R - 3,; its followers in
    their order in ``held``, the R > 3 shape), the off-line shapes (n, 3) NaN (a row's flag:
    deviation_S is measured), the planner's state 0, the outputs fresh (clearance inf, the
    running indexes 0). n = 0: a scenario without obstacles (zero-size
    arrays, never read)."""
    World = _kernels().World
    s = settings
    return World(planner, s.radius, s.margin, s.region, s.offset_max, s.offset_step, s.sample_period,
                 s.samples_ahead, s.omega, s.offset_rate, s.offset_acc, s.blend_rate, s.blend_acc, s.w_blend,
                 s.w_offset, s.w_change, column_shape(robots, held), np.zeros((n, circles, 3)),
                 np.zeros((n, walls, 4)), np.zeros((n, 2), np.int64), np.full((n, 3), np.nan),
                 np.zeros((n, STATE_SIZE)), np.full((n, robots), np.inf), np.zeros(n, dtype=bool),
                 np.full(n, np.inf), *(np.zeros(n) for _ in range(5)))


def coerce_reactive(value: ReactivePlanner | Mapping[str, Any] | None) -> ReactivePlanner:
    """ReactivePlanner from itself, None (the defaults) or a dict of overrides; an unknown
    setting is a ConfigError naming the known ones."""
    return coerce_settings(ReactivePlanner, value, "reactive_planner", "setting")


def coerce_settings(cls: type, value: Any, arg: str, item: str) -> Any:
    """A settings dataclass ``cls`` from itself, None (its defaults) or a dict of overrides;
    ConfigError for an unknown key (naming the known ones) or another type. ``arg``: the
    argument's name, ``item``: what one field is ("weight", "setting")."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        known = [f.name for f in fields(cls)]
        unknown = sorted(set(value) - set(known))
        if unknown:
            raise ConfigError(f"unknown {arg} {item}(s) {unknown}; known: {', '.join(known)}")
        return cls(**value)
    raise ConfigError(f"{arg} must be a {cls.__name__} or a dict of {item}s, got {type(value).__name__}")


def _writeable(array: np.ndarray) -> np.ndarray:
    """``array``, or a copy if it is read-only (for arrays nobody writes)."""
    return array if array.flags.writeable else array.copy()


def _read_only(array: np.ndarray) -> np.ndarray:
    """A read-only view of ``array`` (made once: the kernel keeps writing the array)."""
    view = array.view()
    view.flags.writeable = False
    return view
