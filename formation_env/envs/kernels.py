"""The environment step as one compiled call (see :class:`formation_env.envs.core.FormationCore`).

A step of N formations runs the layers of the paper's Fig. 1 in order, one small stage each
over all its formations: ``_apply_action``, ``_integrate``, ``_measure``, ``_plan``,
``_control``, ``_compensate``, ``_observe``, ``_reward_done``. Every equation is the one compiled
function that the numpy APIs use too (:mod:`formation_env.robot.kernels`,
:mod:`formation_env.geometry.kernels`, :mod:`formation_env.planning.kernels`,
:mod:`formation_env.control.kernels`, :mod:`formation_env.compensation.kernels`,
:mod:`formation_env.sim.kernels`); this module wires them and holds the RL-specific parts
(observation layout, reward). Done in Python, the same step made ~60 small numpy calls
per step: ~300 us at N = 1.

The step's inputs are named records (:class:`StepConfig`, :class:`Robots`, :class:`Plans`,
:class:`Control`, :class:`Compensation`, :class:`Signals`, :class:`Outputs`): NamedTuples of
arrays and scalars, which compiled code reads by name at no cost. They travel into the call
inside one :class:`StepRecords` (a ``numba.experimental.structref``): a structref argument
costs ~1 us per call from Python where the ~46 positional arrays it replaces cost ~3.5 us
(numba types every argument at each call; each more structref argument costs ~1 us more,
hence one), and its constructor is compiled once and cached like the kernels
(:func:`make_step_records`; numba's own compiles afresh in every process). Inside, the step
takes the records out of the structref once, and each stage reads the fields it needs once,
at its top, before its loop over the formations: a field read (of a structref or a
NamedTuple) inside that loop costs reference counting per formation and read (the step
took ~1.7x as long at N = 4096 with the stages called per formation).

A record holds the caller's arrays themselves (the step writes into them in place): each
must already have the record's dtype, dimensions, and be C-contiguous and writeable
(:func:`checked` says which field is not; a silent copy would leave the caller reading
arrays the step never writes, and another layout would compile the step again).

``formation_env.control.kernels`` is imported here (the env runs the baseline layers for the
compensation and residual action layers); this module is itself imported lazily by the core.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import types
from numba.experimental import structref

from formation_env._jit import inline, jit
from formation_env.compensation.kernels import NONE, compensate, leak_factors, saturation
from formation_env.control.kernels import (
    cluster_velocities,
    control_law,
    differentiate,
    formation_error,
    robot_velocities,
)
from formation_env.envs.constants import (
    CONTROL,
    OBS_OWN_ERROR,
    OBS_PATH_HEADING,
    OBS_PREV_ACTION,
    OBS_Q_DES_DOT,
    OBS_Q_ERR,
    OBS_ROBOT_ID,
    OBS_V_D,
    OBS_V_D_DOT,
    OBS_V_ERR,
    OBS_V_REF_BASE,
    OBS_VELOCITY,
    PLANNING,
)
from formation_env.geometry.kernels import (
    SMALL_ANGLE,
    degenerate,
    follower_offset,
    follower_point,
    forward_trig,
    inverse,
    inverse_cs,
    norm2,
    small_angle_cos_sin,
    wrap,
)
from formation_env.obstacles.constants import PROXIMITY_RANGE
from formation_env.obstacles.kernels import (
    circle_distance,
    nearest_k_into,
    nearest_obstacle,
    ray_distance,
    segment_distance,
)
from formation_env.online.constants import AGENT, BLENDS, REACTIVE
from formation_env.online.kernels import apply_change, clearance_of, reactive_plan, second_order
from formation_env.planning.kernels import blend_point, path_pose, random_plan_rows, shape_point, table_point
from formation_env.robot.kernels import coefficients_row, rk4_range
from formation_env.sim.constants import PAYLOAD_THETA_INDICES as PAYLOAD_THETA
from formation_env.sim.constants import STREAM_NOISE, STREAM_RESET
from formation_env.sim.kernels import box_muller_row, start_episodes, uniform_row, ziggurat_row

#: StepConfig.noise: none, or how the normals are drawn (rng.NOISE_METHODS' order + 1)
NO_NOISE, NOISE_BOX_MULLER, NOISE_ZIGGURAT = 0, 1, 2
#: normals of the sensor noise per robot ([x, y, psi, u, w]; lane 5 i + c of its formation's row)
LANES_PER_ROBOT = 5

# error codes returned by the kernel
OK, PATH_STOPPED = 0, 2


# ---------------------------------------------------------------------- the records
class StepConfig(NamedTuple):
    """The step's constants (FormationCore's configuration, rebuilt when it changes)."""

    dt: float  # Ts [s]
    w_pose: float  # reward weights (RewardWeights)
    w_shape: float
    w_velocity: float
    w_effort: float
    w_failure: float
    collision: float  # [m] two robots closer end the episode
    divergence: float  # ||q_err_P|| + ||q_err_S|| above this ends it
    max_cycles: int  # steps before truncation
    layer: int  # the action layer's code (envs.constants: VELOCITY, COMPENSATION, RESIDUAL)
    control: int  # 1: the control layer runs (ActionLayer.runs_control)
    base: int  # 1: v_ref = base compensator + a residual_scale (ActionLayer.has_base)
    substeps: int  # RK4 substeps per Ts
    obs_clip: float  # clipped observation entries lie in +- this
    noise: int  # NO_NOISE, NOISE_BOX_MULLER or NOISE_ZIGGURAT
    residual_scale: np.ndarray  # (2,) [m/s, rad/s] residual at |a| = 1
    # observation scales, as reciprocals (a multiply, not a divide, per entry)
    inv_v_max: np.ndarray  # (2,) [u, w]
    inv_acc_scale: np.ndarray  # (2,) [u, w]
    inv_err_scale: np.ndarray  # (6,) q_err
    inv_qdot_scale: np.ndarray  # (6,) q_des_dot
    noise_std: np.ndarray  # (5,) sensor noise std [x, y, psi, u, w]
    w_deviation: float  # reward weight of the references' change (|o| + l) (RewardWeights.deviation)
    w_proximity: float  # reward weight of a robot's closeness to an obstacle (RewardWeights.proximity)
    point_speed: float  # [m/s] the control layer's point velocity at |a| = 1
    obs_extra: int  # offset of the obstacle observation block (-1: none)
    obs_k: int  # the K nearest obstacles in it
    obs_lidar: int  # lidar rays in it
    lidar_range: float  # [m]
    lidar_angles: np.ndarray  # (obs_lidar,) ray angles from the heading [rad]


class Robots(NamedTuple):
    """The robot layer: the simulator's arrays (BatchSimulator), updated in place."""

    state: np.ndarray  # (5, N, R) x, y, psi, u, w (R robots per formation)
    trig: np.ndarray  # (2, N, R) scratch: cos, sin of the headings from the integrator
    steps: np.ndarray  # (N,) int64 steps since reset
    ref_max: np.ndarray  # (N, R, 2) v_ref clip [u, w]
    delta: np.ndarray  # (N, R, 2) additive uncertainty of eq. 8
    coef: np.ndarray  # (N, R, 6) the dynamics' coefficients from theta
    a: np.ndarray  # (N, R) point-of-interest offsets [m]
    limits: np.ndarray  # (4,) [u_max, w_max, du_max, dw_max]
    seeds: np.ndarray  # (N,) uint64 formation seeds (the sensor noise's keys)
    episodes: np.ndarray  # (N,) uint64 episode counters
    theta: np.ndarray  # (N, R, 6) true theta (a payload event scales it)
    payload_at: np.ndarray  # (N,) int64 step of the payload event (-1: none)
    payload_factor: np.ndarray  # (N,) its factor


class Plans(NamedTuple):
    """The planning layer: PlanTable.arrays, in its order."""

    offset: np.ndarray  # (N, 2) path offset
    velocity: np.ndarray  # (N, 2)
    terms: np.ndarray  # (3, N, 2, K) amplitude, frequency, phase
    times: np.ndarray  # (N, M) shape switch times
    shapes: np.ndarray  # (N, M + 1, 3)
    transition: np.ndarray  # (N,)
    tables: np.ndarray  # (U, R, 12) trajectory tables [q_des, q_des_dot] per row
    index: np.ndarray  # (N, 2) int64 [table slot (-1: analytic), its K]
    followers: np.ndarray  # (N, M + 1, 2R - 6) the followers' places d_k [m] at each shape of the
    # schedule (times, transition: the triangle's); R = 3: zero columns


class Control(NamedTuple):
    """The control layer (eq. 6, v_d differencing); zero-size arrays for the velocity layer."""

    kappa: np.ndarray  # (2R,) eq. 6's gains, one per entry of q
    saturation: np.ndarray  # (2R,) inf: none
    rate_clip: np.ndarray  # (2,) bound on |v_d_dot|
    prev_v_d: np.ndarray  # (N, R, 2) the last v_d (NaN after a reset)


class Compensation(NamedTuple):
    """The compensator under the residual (Compensator.kernel_args(), in its order); kind
    NONE and zero-size arrays for the other layers."""

    kind: int  # compensation.kernels NONE, FIXED, ADAPTIVE
    theta: np.ndarray  # (N, R, 6) theta^, adapted in place
    bounds: np.ndarray  # (N, 2, R, 6) projection set
    adapt: np.ndarray  # (12,) gamma, gamma Gamma
    gains: np.ndarray  # (4,) T(v_err) gains


class Signals(NamedTuple):
    """The layers' signals at the last observation (FormationCore.signals)."""

    pose: np.ndarray  # (N, R, 3) measured [x, y, psi]
    velocity: np.ndarray  # (N, R, 2) measured [u, w]
    q: np.ndarray  # (N, 2R) the triangle's six (eqs. 3-4), then the followers' d_k
    q_des: np.ndarray  # (N, 2R)
    q_des_dot: np.ndarray  # (N, 2R)
    q_err: np.ndarray  # (N, 2R)
    v_d: np.ndarray  # (N, R, 2)
    v_d_dot: np.ndarray  # (N, R, 2)
    v_err: np.ndarray  # (N, R, 2)
    v_ref_base: np.ndarray  # (N, R, 2) the compensator's v_ref under the residual
    v_ref: np.ndarray  # (N, R, 2) sent to the robots in the last step
    prev_action: np.ndarray  # (N, R, 2) the last (clipped) action


class Outputs(NamedTuple):
    """What a step returns besides the observation (written each step; the running
    indexes accumulate over the episode)."""

    reward: np.ndarray  # (N, R)
    terminated: np.ndarray  # (N,) bool: collision or diverged
    truncated: np.ndarray  # (N,) bool: max_cycles reached and not terminated
    collision: np.ndarray  # (N,) bool
    diverged: np.ndarray  # (N,) bool: non-finite state, error above divergence, degenerate
    degenerate: np.ndarray  # (N,) bool: the measured triangle is degenerate
    iae_p: np.ndarray  # (N,) sum Ts ||e_P||
    iae_s: np.ndarray  # (N,) sum Ts ||e_S|| (e_S: q_err[3:], the followers' d_k errors too)
    itae_p: np.ndarray  # (N,) sum t Ts ||e_P||
    itae_s: np.ndarray  # (N,) sum t Ts ||e_S||
    sse_p: np.ndarray  # (N,) sum Ts ||e_P||^2
    sse_s: np.ndarray  # (N,) sum Ts ||e_S||^2
    effort: np.ndarray  # (N,) sum Ts mean_i ||v_ref_i||^2


class World(NamedTuple):
    """The obstacles each formation faces and the on-line planning layer
    (:mod:`formation_env.online`); zero obstacles and NO_PLANNER for the scenarios without
    them (the step then does none of this record's work). Outputs updated every step."""

    planner: int  # online.constants NO_PLANNER, REACTIVE or AGENT (the planning action layer)
    radius: float  # [m] a robot's footprint for obstacle contact (obstacles.constants.ROBOT_RADIUS)
    margin: float  # [m] the reactive planner's clearance target
    region: float  # [m] the plan's centroid this close to an obstacle: "in the obstacle region"
    offset_max: float  # [m] the reactive planner's lateral offsets: +- this ...
    offset_step: float  # [m] ... every this
    sample_period: float  # [s] its samples of the plan ...
    samples_ahead: int  # ... this many ahead
    omega: float  # [rad/s] its second-order filter's natural frequency
    offset_rate: float  # [m/s] |o_dot| bound
    offset_acc: float  # [m/s^2] |o_ddot| bound
    blend_rate: float  # [1/s] |l_dot| bound
    blend_acc: float  # [1/s^2] |l_ddot| bound
    w_blend: float  # its cost weights
    w_offset: float
    w_change: float
    column: np.ndarray  # (3,) the column shape
    circles: np.ndarray  # (N, C, 3) rows [cx, cy, r], formation n's first counts[n, 0] valid
    segments: np.ndarray  # (N, S, 4) rows [ax, ay, bx, by], first counts[n, 1] valid
    counts: np.ndarray  # (N, 2) int64
    base_shape: np.ndarray  # (N, 3) the off-line plan's shape (deviation_s; NaN: not measured)
    state: np.ndarray  # (N, 4) [o, l, o_dot, l_dot] (online.constants STATE_*), zero at reset
    clearance: np.ndarray  # (N, 3) each robot's footprint to the nearest obstacle [m] (inf: none)
    hit: np.ndarray  # (N,) bool: a robot touched an obstacle this step (ends the episode)
    min_clearance: np.ndarray  # (N,) running min of clearance over the episode
    deviation_p: np.ndarray  # (N,) sum Ts |o|: the references' centroid off the plan [m s]
    deviation_s: np.ndarray  # (N,) sum Ts ||S_ref - base_shape||
    region_time: np.ndarray  # (N,) time spent in the obstacle region [s]
    iae_p_region: np.ndarray  # (N,) sum Ts ||e_P|| in the region (iae_p - this: outside)
    iae_s_region: np.ndarray  # (N,) sum Ts ||e_S|| in the region


class _Work(NamedTuple):
    """What the stages of one call hand each other, row n - lo for formation n."""

    finite: np.ndarray  # (m,) bool: the state was finite (else zeroed: the episode ends)
    cpsi: np.ndarray  # (m, R) cos of the measured headings
    spsi: np.ndarray  # (m, R) sin
    q_trig: np.ndarray  # (m, 4) the trig terms of J^-1 at the measured q (forward_trig)
    c_des: np.ndarray  # (m,) cos psiFd of the plan
    s_des: np.ndarray  # (m,) sin psiFd
    region: np.ndarray  # (m,) bool: the plan's centroid is in the obstacle region


#: each record's array fields: (dtype, ndim); the other fields are float or int scalars
_ARRAYS = {
    StepConfig: dict.fromkeys(("residual_scale", "inv_v_max", "inv_acc_scale", "inv_err_scale",
                               "inv_qdot_scale", "noise_std", "lidar_angles"), ("float64", 1)),
    Robots: {"state": ("float64", 3), "trig": ("float64", 3), "steps": ("int64", 1),
             "ref_max": ("float64", 3), "delta": ("float64", 3), "coef": ("float64", 3),
             "a": ("float64", 2), "limits": ("float64", 1), "seeds": ("uint64", 1),
             "episodes": ("uint64", 1), "theta": ("float64", 3), "payload_at": ("int64", 1),
             "payload_factor": ("float64", 1)},
    Plans: {"offset": ("float64", 2), "velocity": ("float64", 2), "terms": ("float64", 4),
            "times": ("float64", 2), "shapes": ("float64", 3), "transition": ("float64", 1),
            "tables": ("float64", 3), "index": ("int64", 2), "followers": ("float64", 3)},
    Control: {"kappa": ("float64", 1), "saturation": ("float64", 1), "rate_clip": ("float64", 1),
              "prev_v_d": ("float64", 3)},
    Compensation: {"theta": ("float64", 3), "bounds": ("float64", 4), "adapt": ("float64", 1),
                   "gains": ("float64", 1)},
    Signals: {**dict.fromkeys(("pose", "velocity", "v_d", "v_d_dot", "v_err", "v_ref_base", "v_ref",
                               "prev_action"), ("float64", 3)),
              **dict.fromkeys(("q", "q_des", "q_des_dot", "q_err"), ("float64", 2))},
    World: {"column": ("float64", 1), "circles": ("float64", 3), "segments": ("float64", 3),
            "counts": ("int64", 2), "base_shape": ("float64", 2), "state": ("float64", 2),
            "clearance": ("float64", 2), "hit": ("bool", 1),
            **dict.fromkeys(("min_clearance", "deviation_p", "deviation_s", "region_time", "iae_p_region",
                             "iae_s_region"), ("float64", 1))},
    Outputs: {"reward": ("float64", 2),
              **dict.fromkeys(("terminated", "truncated", "collision", "diverged", "degenerate"),
                              ("bool", 1)),
              **dict.fromkeys(("iae_p", "iae_s", "itae_p", "itae_s", "sse_p", "sse_s", "effort"),
                              ("float64", 1))},
}
_INTS = {"max_cycles", "layer", "control", "base", "substeps", "noise", "kind", "planner", "samples_ahead",
         "obs_extra", "obs_k", "obs_lidar"}


def checked(record: NamedTuple) -> NamedTuple:
    """``record`` with its scalars as Python float / int; TypeError naming the first array
    field that has not the record's dtype and dimensions or is not C-contiguous and
    writeable (the step writes into the arrays themselves: no conversion, no copy)."""
    arrays = _ARRAYS[type(record)]
    values = []
    for name, value in zip(record._fields, record, strict=True):
        if name in arrays:
            dtype, ndim = arrays[name]
            if not (isinstance(value, np.ndarray) and value.dtype == np.dtype(dtype) and value.ndim == ndim
                    and value.flags.c_contiguous and value.flags.writeable):
                got = (f"{value.dtype} {value.ndim}-d, C-contiguous {value.flags.c_contiguous}, writeable "
                       f"{value.flags.writeable}" if isinstance(value, np.ndarray) else type(value).__name__)
                raise TypeError(f"{type(record).__name__}.{name} must be a C-contiguous writeable {dtype} "
                                f"array of {ndim} dimensions, got {got}")
        elif name in _INTS:
            value = int(value)
        else:
            value = float(value)
        values.append(value)
    return type(record)(*values)


@structref.register
class StepRecordsType(types.StructRef):
    """numba's type of :class:`StepRecords` (fields typed as given, never as literals)."""

    def preprocess_fields(self, fields):  # pragma: no cover - numba's typing
        return tuple((name, types.unliteral(t)) for name, t in fields)


class StepRecords(structref.StructRefProxy):
    """The step's records in one structref (the kernel's argument): StepRecords(config,
    robots, plans, control, compensation, signals, outputs, world), each checked (:func:`checked`).
    Read back from Python as attributes (the records given, no compiled call). Immutable:
    build a new one when a record changes (~0.2 ms: the checks and numba's typing of the records)."""

    def __new__(cls, config: StepConfig, robots: Robots, plans: Plans, control: Control,
                compensation: Compensation, signals: Signals, outputs: Outputs, world: World) -> StepRecords:
        parts = tuple(checked(r) for r in (config, robots, plans, control, compensation, signals, outputs,
                                           world))
        for part, kind in zip(parts, _PARTS, strict=True):
            if type(part) is not kind:
                raise TypeError(f"StepRecords: expected a {kind.__name__}, got {type(part).__name__}")
        _check_counts(parts)
        self = make_step_records(*parts)  # cached: numba's default constructor compiles in every process
        self._parts = parts
        return self

    config = property(lambda self: self._parts[0], doc="StepConfig")
    robots = property(lambda self: self._parts[1], doc="Robots")
    plans = property(lambda self: self._parts[2], doc="Plans")
    control = property(lambda self: self._parts[3], doc="Control")
    compensation = property(lambda self: self._parts[4], doc="Compensation")
    signals = property(lambda self: self._parts[5], doc="Signals")
    outputs = property(lambda self: self._parts[6], doc="Outputs")
    world = property(lambda self: self._parts[7], doc="World")

    def __reduce__(self):  # a structref cannot be pickled; its records can
        return StepRecords, self._parts


_PARTS = (StepConfig, Robots, Plans, Control, Compensation, Signals, Outputs, World)

#: (record, field): (axis of the N formations (None: none), axis of the robots, its length:
#: "R", "2R" (one entry per q entry) or "2R-6" (the followers' d_k)) of the arrays indexed by
#: those counts
_COUNTED = {
    **{(Robots, f): (1, 2, "R") for f in ("state", "trig")},
    **{(Robots, f): (0, 1, "R") for f in ("ref_max", "delta", "coef", "a", "theta")},
    (Plans, "followers"): (0, 2, "2R-6"),
    (Control, "kappa"): (None, 0, "2R"), (Control, "saturation"): (None, 0, "2R"),
    (Control, "prev_v_d"): (0, 1, "R"), (Compensation, "theta"): (0, 1, "R"),
    (Compensation, "bounds"): (0, 2, "R"),
    **{(Signals, f): (0, 1, "R") for f in ("pose", "velocity", "v_d", "v_d_dot", "v_err", "v_ref_base",
                                           "v_ref", "prev_action")},
    **{(Signals, f): (0, 1, "2R") for f in ("q", "q_des", "q_des_dot", "q_err")},
    (Outputs, "reward"): (0, 1, "R"), (World, "clearance"): (0, 1, "R"),
}


def _check_counts(parts: tuple) -> None:
    """ValueError naming the first array whose formation or robot count is not the robots'
    state's (N, R): the step indexes them with those counts, unchecked (the zero-size
    arrays of a record that is never read, e.g. no_control()'s, pass)."""
    n, r = parts[1].state.shape[1:]
    lengths = {"R": r, "2R": 2 * r, "2R-6": 2 * r - 6}
    for part in parts:
        for name in part._fields:
            spec = _COUNTED.get((type(part), name))
            if spec is None:
                continue
            ax_n, ax_r, kind = spec
            value = getattr(part, name)
            if value.size == 0 and type(part) is not Plans:
                continue
            want = lengths[kind]
            if (ax_n is not None and value.shape[ax_n] != n) or value.shape[ax_r] != want:
                raise ValueError(f"{type(part).__name__}.{name} has shape {value.shape}: expected {n} "
                                 f"formations of {r} robots (axis {ax_r}: {want})")
structref.define_proxy(StepRecords, StepRecordsType, ["config", "robots", "plans", "control", "compensation",
                                                     "signals", "outputs", "world"])


@jit
def make_step_records(config, robots, plans, control, compensation, signals, outputs,
                      world):  # pragma: no cover
    """The StepRecords structref (compiled once and cached, unlike numba's own constructor)."""
    return StepRecords(config, robots, plans, control, compensation, signals, outputs, world)


def no_control() -> Control:
    """The Control record of the velocity layer (never read: zero-size arrays)."""
    return Control(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros((0, 3, 2)))  # (R: never read)


def no_compensation() -> Compensation:
    """The Compensation record of the layers without a compensator (never read)."""
    return Compensation(NONE, np.zeros((0, 3, 6)), np.zeros((0, 2, 3, 6)), np.zeros(0), np.zeros(0))


# ---------------------------------------------------------------------- the stages
# Each stage runs over formations lo..hi - 1 (those observed: all when stepping, else the
# active ones) and reads its records' fields once, at its top (see the module docstring).
# Formations share nothing that is written, so running a stage for all of them before the
# next gives each formation the same operations in the same order as one at a time.
@inline
def _put(obs, n, i, k, value, clip):  # pragma: no cover - compiled
    obs[n, i, k] = min(max(value, -clip), clip)


@inline
def _apply_action(lo, hi, action, cfg, robots, sig, ctrl, comp):  # pragma: no cover - compiled
    """Payload events due (theta and coef, before the integration, as
    BatchSimulator.apply_events does), then v_ref from the normalised actions: clipped to
    [-1, 1], scaled (or added to v_ref_base: residual; v_ref_base itself: planning, whose
    actions the on-line stage reads), clipped to +-ref_max. The control layer: the actions
    are the robots' point velocities, K_r^-1 (eq. 2) makes them v_d, and the compensator
    v_ref, now (with the last measured v)."""
    steps, ref_max, theta, coef = robots.steps, robots.ref_max, robots.theta, robots.coef
    payload_at, payload_factor = robots.payload_at, robots.payload_factor
    v_base, v_ref, prev_a = sig.v_ref_base, sig.v_ref, sig.prev_action
    residual, scale = cfg.base != 0, cfg.residual_scale
    planning, control_layer = cfg.layer == PLANNING, cfg.layer == CONTROL
    robots_per = v_ref.shape[1]
    if control_layer:
        _control_layer_action(lo, hi, action, cfg, robots, sig, ctrl, comp)
    for n in range(lo, hi):
        if payload_at[n] == steps[n]:  # a payload event (-1: none): before integrating
            f = payload_factor[n]
            for i in range(robots_per):
                for j in PAYLOAD_THETA:
                    theta[n, i, j] *= f
                coefficients_row(theta[n, i], coef[n, i])
        if control_layer:
            continue  # (v_ref written by _control_layer_action)
        for i in range(robots_per):
            for j in range(2):
                u = min(max(action[n, i, j], -1.0), 1.0)
                if planning:
                    r = v_base[n, i, j]
                elif residual:
                    r = v_base[n, i, j] + u * scale[j]
                else:
                    r = u * ref_max[n, i, j]
                v_ref[n, i, j] = min(max(r, -ref_max[n, i, j]), ref_max[n, i, j])
                prev_a[n, i, j] = u


@inline
def _control_layer_action(lo, hi, action, cfg, robots, sig, ctrl, comp):  # pragma: no cover - compiled
    """The ``control`` action layer: v_d = K_r^-1 of each robot's point velocity
    a * point_speed in its own frame (u = forward, w = left / a), v_d_dot by the backward
    difference, then the compensator (eqs. 9-10, theta^ adapted) into v_ref_base and
    v_ref (clipped to +-ref_max). The measured v is the last observation's."""
    ref_max, a_poi = robots.ref_max, robots.a
    v_base, v_ref, prev_a, vel = sig.v_ref_base, sig.v_ref, sig.prev_action, sig.velocity
    v_d, v_d_dot, speed, dt = sig.v_d, sig.v_d_dot, cfg.point_speed, cfg.dt
    prev_vd, rate_clip = ctrl.prev_v_d, ctrl.rate_clip
    kind, theta, bounds, adapt, gains = comp
    robots_per = v_ref.shape[1]
    sat = np.empty((robots_per, 2))
    decay = leak_factors(adapt, dt)
    for n in range(lo, hi):
        for i in range(robots_per):
            fwd = min(max(action[n, i, 0], -1.0), 1.0)
            left = min(max(action[n, i, 1], -1.0), 1.0)
            prev_a[n, i, 0], prev_a[n, i, 1] = fwd, left
            v_d[n, i, 0], v_d[n, i, 1] = fwd * speed, left * speed / a_poi[n, i]
        differentiate(v_d[n], prev_vd[n], dt, rate_clip, v_d_dot[n])
        saturation(v_d[n], vel[n], gains, sat)
        compensate(kind, theta[n], bounds[n], adapt, v_d[n], v_d_dot[n], vel[n], sat, dt, v_base[n], decay)
        for i in range(robots_per):
            for j in range(2):
                v_ref[n, i, j] = min(max(v_base[n, i, j], -ref_max[n, i, j]), ref_max[n, i, j])


@inline
def _integrate(lo, hi, cfg, robots, sig):  # pragma: no cover - compiled
    """The robot layer: RK4 over Ts for the robots of formations lo..hi - 1 (leaving the
    headings' cos, sin in robots.trig), then the step counters."""
    per = robots.state.shape[2]
    m = robots.state.shape[1] * per
    rk4_range(robots.state.reshape(5, m), sig.v_ref.reshape(m, 2), robots.ref_max.reshape(m, 2),
              robots.delta.reshape(m, 2), robots.coef.reshape(m, 6), robots.a.reshape(m), cfg.dt,
              cfg.substeps, robots.limits, robots.trig.reshape(2, m), per * lo, per * hi)
    steps = robots.steps
    for n in range(lo, hi):
        steps[n] += 1


@inline
def _measure(lo, hi, stepping, active, cfg, robots, sig, out, w):  # pragma: no cover - compiled
    """Sensors and the measured formation: pose and velocity with the sensor noise drawn
    from (seed, episode, step) on STREAM_NOISE (BatchSimulator.measurement_noise's numbers
    to the bit), q (eqs. 3-5; for R > 3 the followers' d_k in the measured triangle's frame),
    the trig terms of J^-1 and the degenerate flag (the triangle's). A non-finite
    state (an unstable loop without limits) is zeroed first: the episode ends."""
    state, trig, steps = robots.state, robots.trig, robots.steps
    seeds, episodes = robots.seeds, robots.episodes
    pose, vel, q, degen = sig.pose, sig.velocity, sig.q, out.degenerate
    finite, cpsi, spsi, q_trig = w.finite, w.cpsi, w.spsi, w.q_trig
    noise, std = cfg.noise, cfg.noise_std
    per = state.shape[2]
    lanes = LANES_PER_ROBOT * per
    uni = np.empty(2 * lanes)
    words = np.empty(lanes, np.uint64)  # the ziggurat's scratch
    z = np.zeros(lanes)  # stays 0 without noise
    stream = np.uint64(STREAM_NOISE)
    x = np.empty(2 * per)
    for n in range(lo, hi):
        if not (stepping or active[n]):
            continue
        k = n - lo
        total = 0.0  # inf or NaN anywhere makes the sum non-finite
        for c in range(5):
            for i in range(per):
                total += state[c, n, i]
        finite[k] = math.isfinite(total)
        if not finite[k]:
            state[:, n, :] = 0.0
        # noise: z * std, lane 5 i + c, as measurement_noise's reshape
        if noise == NOISE_BOX_MULLER:
            uniform_row(seeds[n], episodes[n], np.uint64(steps[n]), stream, uni)
            box_muller_row(uni, z)
        elif noise == NOISE_ZIGGURAT:
            ziggurat_row(seeds[n], episodes[n], np.uint64(steps[n]), stream, z, words)
        for i in range(per):
            for c in range(3):
                pose[n, i, c] = state[c, n, i] + z[5 * i + c] * std[c]
            e_psi = z[5 * i + 2] * std[2]
            if e_psi != 0.0:
                pose[n, i, 2] = wrap(pose[n, i, 2])
            vel[n, i, 0] = state[3, n, i] + z[5 * i + 3] * std[3]
            vel[n, i, 1] = state[4, n, i] + z[5 * i + 4] * std[4]
            x[2 * i], x[2 * i + 1] = pose[n, i, 0], pose[n, i, 1]
            if stepping and finite[k] and e_psi == 0.0:  # no heading noise: the integrator's
                cpsi[k, i], spsi[k, i] = trig[0, n, i], trig[1, n, i]
            elif stepping and finite[k] and noise == NOISE_ZIGGURAT and abs(e_psi) < SMALL_ANGLE:
                # the integrator's cos, sin turned by the noise: three libm sincos saved (equal
                # to libm's to ~1e-16, not bit for bit, so Box-Muller keeps libm: its numbers
                # are the earlier versions', to the bit)
                c_e, s_e = small_angle_cos_sin(e_psi)
                c, s = trig[0, n, i], trig[1, n, i]
                cpsi[k, i], spsi[k, i] = c * c_e - s * s_e, s * c_e + c * s_e
            else:
                cpsi[k, i], spsi[k, i] = math.cos(pose[n, i, 2]), math.sin(pose[n, i, 2])
        r = forward_trig(x[0], x[1], x[2], x[3], x[4], x[5])
        q[n, 0], q[n, 1], q[n, 2], q[n, 3], q[n, 4], q[n, 5] = r[:6]
        q_trig[k, 0], q_trig[k, 1], q_trig[k, 2], q_trig[k, 3] = r[6:]
        for i in range(3, per):  # the followers in the triangle's frame
            q[n, 2 * i], q[n, 2 * i + 1] = follower_offset(r[8], r[9], x[2 * i] - q[n, 0],
                                                           x[2 * i + 1] - q[n, 1])
        degen[n] = degenerate(x[0], x[1], x[2], x[3], x[4], x[5])


@inline
def _plan(lo, hi, stepping, active, cfg, plans, robots, sig, w):  # pragma: no cover - compiled
    """The planning layer at t = steps Ts (never drifts): q_des, q_des_dot from the
    formation's table (row steps exactly) or its path and shape schedule, then the
    followers' places (R > 3), blended on the triangle's schedule. Returns OK or
    PATH_STOPPED (a path that cannot continue)."""
    offset, velocity, terms, times, shapes, transition, table, index, followers = plans
    amp, freq, phase = terms[0], terms[1], terms[2]
    steps, q_des, q_des_dot, dt = robots.steps, sig.q_des, sig.q_des_dot, cfg.dt
    c_out, s_out = w.c_des, w.s_des
    code = OK
    for n in range(lo, hi):
        if not (stepping or active[n]):
            continue
        t = steps[n] * dt
        if table.shape[0] != 0 and index[n, 0] >= 0:  # zero-size tables: only this size check
            ok = True
            c_des, s_des = table_point(table, index[n, 0], index[n, 1], float(steps[n]), q_des, q_des_dot, n)
        else:  # (branching here, not in an inline helper, is free: see table_point)
            ok, c_des, s_des = path_pose(offset, velocity, amp, freq, phase, n, t, q_des[n], q_des_dot[n])
            shape_point(times, shapes, transition, n, t, q_des[n], q_des_dot[n])
        if followers.shape[2] != 0:  # R > 3 (analytic plans only)
            blend_point(times, followers, transition, n, t, q_des[n], q_des_dot[n], 6)
        c_out[n - lo], s_out[n - lo] = c_des, s_des
        if not ok:
            code = PATH_STOPPED
    return code


@inline
def _online(lo, hi, stepping, active, cfg, plans, world, robots, sig, w):  # pragma: no cover - compiled
    """The on-line planning layer: whether the plan's centroid is in the obstacle region,
    then the change of q_des, q_des_dot: REACTIVE, the reactive planner's
    (:func:`formation_env.online.kernels.reactive_plan`); AGENT (the planning action
    layer), the filter towards the robots' mean action's targets; after a reset the
    state's change, zero, without a new choice. Nothing for formations without obstacles
    unless the agent plans."""
    circles, segments, counts, state = world.circles, world.segments, world.counts, world.state
    reactive, agent = world.planner == REACTIVE, world.planner == AGENT
    region, column = world.region, world.column
    prev_a, offset_max, omega = sig.prev_action, world.offset_max, world.omega
    offset_rate, offset_acc, blend_rate, blend_acc = world.offset_rate, world.offset_acc, world.blend_rate, \
        world.blend_acc
    p = (world.offset_max, world.offset_step, world.sample_period, world.samples_ahead, world.margin,
         world.radius, world.omega, world.offset_rate, world.offset_acc, world.blend_rate, world.blend_acc,
         world.w_blend, world.w_offset, world.w_change)
    steps, q_des, q_des_dot, dt, in_region = robots.steps, sig.q_des, sig.q_des_dot, cfg.dt, w.region
    num = int(round(2.0 * world.offset_max / world.offset_step)) + 1 if reactive else 0
    ahead = world.samples_ahead + 1
    per = prev_a.shape[1]
    dev_s, base_shape = world.deviation_s, world.base_shape
    planned = np.empty(2 * per)  # R > 3: the plan's shape before the change (deviation_S)
    work = (np.empty((num, BLENDS), np.int64), np.empty((num, BLENDS)), np.empty(num), np.empty((num, ahead)),
            np.empty((BLENDS, ahead)), np.empty(6), np.empty(6), np.empty((1, 6)), np.empty((1, 6)),
            np.empty((per - 3, 2)), np.empty(2 * per - 6), np.empty(2 * per - 6))
    for n in range(lo, hi):
        in_region[n - lo] = False
        if not (stepping or active[n]) or (counts[n, 0] + counts[n, 1] == 0 and not agent):
            continue
        circ, seg = circles[n, :counts[n, 0]], segments[n, :counts[n, 1]]
        in_region[n - lo] = nearest_obstacle(q_des[n, 0], q_des[n, 1], circ, seg)[0] < region
        measured = stepping and per > 3 and base_shape[n, 0] == base_shape[n, 0]
        if measured:
            for j in range(3, 2 * per):
                planned[j] = q_des[n, j]
        if agent:  # the planning layer: the robots' mean action sets the targets
            st = state[n]
            if stepping:
                o_sum = prev_a[n, 0, 0] + prev_a[n, 1, 0] + prev_a[n, 2, 0]
                l_sum = prev_a[n, 0, 1] + prev_a[n, 1, 1] + prev_a[n, 2, 1]
                for i in range(3, per):  # (R = 3: the sums as before, to the bit)
                    o_sum += prev_a[n, i, 0]
                    l_sum += prev_a[n, i, 1]
                o_t = o_sum / per * offset_max
                l_t = min(max(l_sum / per, 0.0), 1.0)
                st[0], st[2] = second_order(st[0], st[2], o_t, omega, offset_rate, offset_acc, dt,
                                            -offset_max, offset_max)
                st[1], st[3] = second_order(st[1], st[3], l_t, omega, blend_rate, blend_acc, dt, 0.0, 1.0)
            apply_change(q_des[n], q_des_dot[n], st[0], st[2], st[1], st[3], column)
        elif reactive:
            if stepping:
                reactive_plan(n, steps[n] * dt, dt, plans, circ, seg, p, column, state[n], q_des[n],
                              q_des_dot[n], work)
            else:
                apply_change(q_des[n], q_des_dot[n], state[n, 0], state[n, 2], state[n, 1], state[n, 3],
                             column)
        if measured:  # deviation_S: the references' shape, followers included, from the plan's
            d2 = 0.0
            for j in range(3, 2 * per):
                d2 += (q_des[n, j] - planned[j]) ** 2
            dev_s[n] += dt * math.sqrt(d2)


@inline
def _control(lo, hi, stepping, active, cfg, ctrl, robots, sig, w):  # pragma: no cover - compiled
    """The formation error, then (compensation and residual layers) the control layer:
    eq. 6, J^-1 and K_r^-1 (eq. 2) to v_d, its backward difference v_d_dot, v_err = v_d - v.
    (One implementation inlined twice: with the constant 3 the paper's triangle gets
    constant loop bounds, as before R robots; the runtime count made this stage ~0.1 ms of
    ~0.35 ms slower at N = 4096, measured with benchmarks/step_stages.py.)"""
    per = sig.velocity.shape[1]
    if per == 3:
        _control_rows(lo, hi, stepping, active, cfg, ctrl, robots, sig, w, 3)
    else:
        _control_rows(lo, hi, stepping, active, cfg, ctrl, robots, sig, w, per)


@inline
def _control_rows(lo, hi, stepping, active, cfg, ctrl, robots, sig, w, per):  # pragma: no cover - compiled
    """:func:`_control` for formations of ``per`` robots."""
    q, q_des, q_des_dot, q_err, vel = sig.q, sig.q_des, sig.q_des_dot, sig.q_err, sig.velocity
    v_d, v_d_dot, v_err = sig.v_d, sig.v_d_dot, sig.v_err
    kappa, sat, rate_clip, prev_vd = ctrl
    a, dt, control, cpsi, spsi, q_trig = robots.a, cfg.dt, cfg.control != 0, w.cpsi, w.spsi, w.q_trig
    agent_control = cfg.layer == CONTROL  # v_d is the agent's (set in _apply_action)
    q_dot_ref, xd = np.empty(2 * per), np.empty(2 * per)
    for n in range(lo, hi):
        if not (stepping or active[n]):
            continue
        formation_error(q_des[n], q[n], q_err[n])
        if agent_control:
            for i in range(per):
                for j in range(2):
                    v_err[n, i, j] = v_d[n, i, j] - vel[n, i, j]
        elif control:
            k = n - lo
            control_law(q_err[n], q_des_dot[n], kappa, sat, q_dot_ref)
            trig = (q_trig[k, 0], q_trig[k, 1], q_trig[k, 2], q_trig[k, 3])
            if per == 3:
                robot_velocities(q[n], trig, q_dot_ref, cpsi[k], spsi[k], a[n], v_d[n])
            else:
                cluster_velocities(q[n], trig, q_dot_ref, cpsi[k], spsi[k], a[n], v_d[n], xd)
            differentiate(v_d[n], prev_vd[n], dt, rate_clip, v_d_dot[n])
            for i in range(per):
                for j in range(2):
                    v_err[n, i, j] = v_d[n, i, j] - vel[n, i, j]


@inline
def _compensate(lo, hi, stepping, active, cfg, comp, sig):  # pragma: no cover - compiled
    """The compensation layer under the residual (eqs. 9-10, theta^ adapted in place):
    v_ref_base, which the next step's action is added to."""
    if cfg.base != 0:
        kind, theta, bounds, adapt, gains = comp
        v_d, v_d_dot, vel, v_base, dt = sig.v_d, sig.v_d_dot, sig.velocity, sig.v_ref_base, cfg.dt
        per = vel.shape[1]
        sat = np.empty((max(hi - lo, 0), per, 2))  # (an empty range: nothing, as env_step's)
        decay = leak_factors(adapt, dt)
        if stepping:  # T(v_d - v) of every robot in one flat loop: ~2x faster than formation by
            # formation (0.38 -> 0.20 ms at N = 4096), the same function, the same numbers
            saturation(v_d.reshape(-1, 2)[per * lo:per * hi], vel.reshape(-1, 2)[per * lo:per * hi], gains,
                       sat.reshape(-1, 2))
        for n in range(lo, hi):
            if stepping or active[n]:
                if not stepping:  # (a reset's few rows)
                    saturation(v_d[n], vel[n], gains, sat[n - lo])
                compensate(kind, theta[n], bounds[n], adapt, v_d[n], v_d_dot[n], vel[n], sat[n - lo], dt,
                           v_base[n], decay)


@inline
def _observe(lo, hi, stepping, active, obs, cfg, robots, sig, w):  # pragma: no cover - compiled
    """The observation rows at the offsets of :data:`formation_env.envs.constants.OBS_FIELDS`
    (the layout: :mod:`formation_env.envs.observation`). R > 3: a follower's own error is
    to its held place, and its robot-id entries are all 0 (the layout does not grow with R)."""
    clip, control, base = cfg.obs_clip, cfg.control != 0, cfg.base != 0 or cfg.layer == CONTROL
    inv_v_max, inv_acc = cfg.inv_v_max, cfg.inv_acc_scale
    inv_err, inv_qdot = cfg.inv_err_scale, cfg.inv_qdot_scale
    q_des, q_err, q_des_dot, pose, vel = sig.q_des, sig.q_err, sig.q_des_dot, sig.pose, sig.velocity
    prev_a, v_d, v_d_dot, v_err, v_base = sig.prev_action, sig.v_d, sig.v_d_dot, sig.v_err, sig.v_ref_base
    ref_max, cpsi, spsi, c_plan, s_plan = robots.ref_max, w.cpsi, w.spsi, w.c_des, w.s_des
    for n in range(lo, hi):
        if not (stepping or active[n]):
            continue
        k = n - lo
        c_des, s_des = c_plan[k], s_plan[k]
        xd = inverse_cs(q_des[n, 0], q_des[n, 1], c_des, s_des, q_des[n, 3], q_des[n, 4], q_des[n, 5])
        # path heading pi/2 - psiFd as (cos, sin) = (sin psiFd, cos psiFd)
        c_path, s_path = s_des, c_des
        for i in range(pose.shape[1]):
            for j in range(6):
                _put(obs, n, i, OBS_Q_ERR + j, q_err[n, j] * inv_err[j], clip)
                _put(obs, n, i, OBS_Q_DES_DOT + j, q_des_dot[n, j] * inv_qdot[j], clip)
            if i < 3:
                dx, dy = xd[2 * i] - pose[n, i, 0], xd[2 * i + 1] - pose[n, i, 1]
            else:  # a follower: its held place in the desired triangle's frame
                px, py = follower_point(q_des[n, 0], q_des[n, 1], c_des, s_des, q_des[n, 2 * i],
                                        q_des[n, 2 * i + 1])
                dx, dy = px - pose[n, i, 0], py - pose[n, i, 1]
            _put(obs, n, i, OBS_OWN_ERROR, cpsi[k, i] * dx + spsi[k, i] * dy, clip)  # own position error,
            _put(obs, n, i, OBS_OWN_ERROR + 1, -spsi[k, i] * dx + cpsi[k, i] * dy, clip)  # robot frame
            # sin, cos of (path heading - own heading), by the difference formulas
            obs[n, i, OBS_PATH_HEADING] = s_path * cpsi[k, i] - c_path * spsi[k, i]
            obs[n, i, OBS_PATH_HEADING + 1] = c_path * cpsi[k, i] + s_path * spsi[k, i]
            for j in range(2):
                _put(obs, n, i, OBS_VELOCITY + j, vel[n, i, j] * inv_v_max[j], clip)
                obs[n, i, OBS_PREV_ACTION + j] = prev_a[n, i, j]
            for j in range(3):
                obs[n, i, OBS_ROBOT_ID + j] = 1.0 if i == j else 0.0
            if control:
                for j in range(2):
                    _put(obs, n, i, OBS_V_D + j, v_d[n, i, j] * inv_v_max[j], clip)
                    _put(obs, n, i, OBS_V_D_DOT + j, v_d_dot[n, i, j] * inv_acc[j], clip)
                    _put(obs, n, i, OBS_V_ERR + j, v_err[n, i, j] * inv_v_max[j], clip)
            if base:
                for j in range(2):
                    _put(obs, n, i, OBS_V_REF_BASE + j, v_base[n, i, j] / ref_max[n, i, j], clip)


@inline
def _observe_world(lo, hi, stepping, active, obs, cfg, world, sig, w):  # pragma: no cover - compiled
    """The obstacle block of the observation (at cfg.obs_extra; the layout:
    :func:`formation_env.envs.observation.extra_fields`): the centroid's error in the path
    frame [along, left] and the planner's change (o / offset_max, l), then per robot the
    K nearest obstacles (closest point in its frame / the formation's size, distance / size,
    mask) and the lidar (distance / range), from its measured pose."""
    base, k_max, rays, clip = cfg.obs_extra, cfg.obs_k, cfg.obs_lidar, cfg.obs_clip
    rng, angles = cfg.lidar_range, cfg.lidar_angles
    circles, segments, counts, state, offset_max = world.circles, world.segments, world.counts, world.state, \
        world.offset_max
    has_world = counts.shape[0] != 0
    q_err, q_des, pose, c_plan, s_plan = sig.q_err, sig.q_des, sig.pose, w.c_des, w.s_des
    rel, dist, mask = np.empty((k_max, 2)), np.empty(k_max), np.empty(k_max, np.bool_)
    # the obstacles within the lidar's range of a robot (the others cannot shorten a ray)
    near_c, near_s = np.empty((circles.shape[1], 3)), np.empty((segments.shape[1], 4))
    for n in range(lo, hi):
        if not (stepping or active[n]):
            continue
        k = n - lo
        c, s = c_plan[k], s_plan[k]  # path direction (sin psi, cos psi) = (s, c); left (-c, s)
        along, left = q_err[n, 0] * s + q_err[n, 1] * c, -q_err[n, 0] * c + q_err[n, 1] * s
        size = max(q_des[n, 3], q_des[n, 4])
        inv = 1.0 / size
        nc, ns = (counts[n, 0], counts[n, 1]) if has_world else (0, 0)
        circ, seg = circles[n, :nc], segments[n, :ns]
        o, lam = (state[n, 0] / offset_max, state[n, 1]) if has_world else (0.0, 0.0)
        for i in range(pose.shape[1]):
            _put(obs, n, i, base, along, clip)
            _put(obs, n, i, base + 1, left, clip)
            obs[n, i, base + 2], obs[n, i, base + 3] = o, lam
            j = base + 4
            if k_max > 0:
                nearest_k_into(pose[n, i, 0], pose[n, i, 1], pose[n, i, 2], circ, seg, rel, dist, mask)
                for m in range(k_max):
                    _put(obs, n, i, j, rel[m, 0] * inv, clip)
                    _put(obs, n, i, j + 1, rel[m, 1] * inv, clip)
                    _put(obs, n, i, j + 2, dist[m] * inv, clip)
                    obs[n, i, j + 3] = 1.0 if mask[m] else 0.0
                    j += 4
            if rays == 0:
                continue
            px, py = pose[n, i, 0], pose[n, i, 1]
            mc = 0
            for m in range(nc):
                if circle_distance(px, py, circ[m, 0], circ[m, 1], circ[m, 2])[0] <= rng:
                    near_c[mc] = circ[m]
                    mc += 1
            ms = 0
            for m in range(ns):
                if segment_distance(px, py, seg[m, 0], seg[m, 1], seg[m, 2], seg[m, 3])[0] <= rng:
                    near_s[ms] = seg[m]
                    ms += 1
            for r in range(rays):
                phi = pose[n, i, 2] + angles[r]
                obs[n, i, j + r] = ray_distance(px, py, math.cos(phi), math.sin(phi), near_c[:mc],
                                                near_s[:ms], rng) / rng


@inline
def _reward_done(lo, hi, cfg, robots, sig, out, world, w):  # pragma: no cover - compiled
    """After a step: reward (RewardWeights), episode end (collision with a robot or an
    obstacle, divergence, truncation) and the running indexes (the World's too). (Inlined
    with the constant 3 for the paper's triangle, as :func:`_control`.)"""
    per = robots.state.shape[2]
    if per == 3:
        _reward_rows(lo, hi, cfg, robots, sig, out, world, w, 3)
    else:
        _reward_rows(lo, hi, cfg, robots, sig, out, world, w, per)


@inline
def _reward_rows(lo, hi, cfg, robots, sig, out, world, w, per):  # pragma: no cover - compiled
    """:func:`_reward_done` for formations of ``per`` robots."""
    state, steps, finite = robots.state, robots.steps, w.finite
    q_err, prev_a, v_ref, v_err = sig.q_err, sig.prev_action, sig.v_ref, sig.v_err
    dt, control, max_cycles = cfg.dt, cfg.control != 0, cfg.max_cycles
    collision_d, divergence = cfg.collision, cfg.divergence
    w_pose, w_shape, w_velocity, w_effort, w_failure = (cfg.w_pose, cfg.w_shape, cfg.w_velocity, cfg.w_effort,
                                                        cfg.w_failure)
    w_deviation, w_proximity, inv_proximity = cfg.w_deviation, cfg.w_proximity, 1.0 / PROXIMITY_RANGE
    reward, terminated_out, truncated, collided, diverged_out = (out.reward, out.terminated, out.truncated,
                                                                 out.collision, out.diverged)
    degen, iae_p, iae_s, itae_p, itae_s = out.degenerate, out.iae_p, out.iae_s, out.itae_p, out.itae_s
    sse_p, sse_s, effort_sum = out.sse_p, out.sse_s, out.effort
    circles, segments, counts = world.circles, world.segments, world.counts
    radius, clearance = world.radius, world.clearance
    hit_out, min_clr, dev_p, dev_s, plan_state = world.hit, world.min_clearance, world.deviation_p, \
        world.deviation_s, world.state
    region_time, iae_p_in, iae_s_in, base_shape, q_des = world.region_time, world.iae_p_region, \
        world.iae_s_region, world.base_shape, sig.q_des
    in_region = w.region
    width = 2 * per
    for n in range(lo, hi):
        t = steps[n] * dt
        e_p = math.sqrt(q_err[n, 0] ** 2 + q_err[n, 1] ** 2 + q_err[n, 2] ** 2)
        e_s2 = q_err[n, 3] ** 2 + q_err[n, 4] ** 2 + q_err[n, 5] ** 2  # the triangle's shape,
        for j in range(6, width):  # then the followers' d_k
            e_s2 += q_err[n, j] ** 2
        e_s = math.sqrt(e_s2)
        d2_min = math.inf  # squared: no square roots; every pair (min: order-free)
        for i in range(per):
            for k in range(i + 1, per):
                dx, dy = state[0, n, i] - state[0, n, k], state[1, n, i] - state[1, n, k]
                d2_min = min(d2_min, dx * dx + dy * dy)
        collision = d2_min < collision_d * collision_d
        if counts.shape[0] != 0:  # a scenario with obstacles (zero-size: none)
            hit = False
            if counts[n, 0] + counts[n, 1] != 0:
                hit = _obstacles_after_step(n, state, circles[n, :counts[n, 0]], segments[n, :counts[n, 1]],
                                            radius, clearance, min_clr)
                if in_region[n - lo]:
                    region_time[n] += dt
                    iae_p_in[n] += dt * e_p
                    iae_s_in[n] += dt * e_s
            # the references' change, with or without obstacles (a planning agent moves them
            # on any scenario)
            dev_p[n] += dt * abs(plan_state[n, 0])
            if per == 3 and base_shape[n, 0] == base_shape[n, 0]:  # NaN: no off-line shape
                dev_s[n] += dt * math.sqrt((q_des[n, 3] - base_shape[n, 0]) ** 2
                                           + (q_des[n, 4] - base_shape[n, 1]) ** 2
                                           + (q_des[n, 5] - base_shape[n, 2]) ** 2)
            # (R > 3: the on-line stage adds the change from the plan's shape at each step)
            hit_out[n] = hit
            collision = collision or hit
        diverged = (not finite[n - lo]) or e_p + e_s > divergence or degen[n]
        terminated = collision or diverged
        terminated_out[n] = terminated
        truncated[n] = steps[n] >= max_cycles and not terminated
        collided[n] = collision
        diverged_out[n] = diverged
        effort = 0.0
        change = 0.0  # the references' change by an on-line planner: |o| [m] + l
        near = counts.shape[0] != 0 and counts[n, 0] + counts[n, 1] != 0
        if counts.shape[0] != 0:
            change = abs(plan_state[n, 0]) + plan_state[n, 1]
        for i in range(per):
            cost = w_pose * e_p + w_shape * e_s + w_deviation * change
            if near:  # the robot's own closeness to an obstacle, 0 beyond PROXIMITY_RANGE
                cost += w_proximity * max(0.0, 1.0 - clearance[n, i] * inv_proximity)
            cost += w_effort * (prev_a[n, i, 0] ** 2 + prev_a[n, i, 1] ** 2)
            if control:
                cost += w_velocity * norm2(v_err[n, i, 0], v_err[n, i, 1])
            reward[n, i] = -dt * cost - (w_failure if terminated else 0.0)
            effort += v_ref[n, i, 0] ** 2 + v_ref[n, i, 1] ** 2
        iae_p[n] += dt * e_p
        iae_s[n] += dt * e_s
        itae_p[n] += dt * t * e_p
        itae_s[n] += dt * t * e_s
        sse_p[n] += dt * (e_p * e_p)
        sse_s[n] += dt * (e_s * e_s)
        effort_sum[n] += dt * (effort / per)


@inline
def _obstacles_after_step(n, state, circles, segments, radius, clearance, min_clr):  # pragma: no cover
    """Each robot's clearance (its footprint to the nearest obstacle) after the step, the
    episode's running minimum; True if one touches (clearance < 0)."""
    hit = False
    for i in range(state.shape[2]):
        d = clearance_of(state[0, n, i], state[1, n, i], circles, segments, radius)
        clearance[n, i] = d
        min_clr[n] = min(min_clr[n], d)
        hit = hit or d < 0.0
    return hit


# ---------------------------------------------------------------------- the step
@jit
def all_finite(values):  # pragma: no cover - compiled
    """True if no element of ``values`` (1-D float64) is NaN or inf: the step's action check,
    ~0.6 us at N = 1 where ``np.isfinite(a).all()`` takes ~2 us (two ufunc calls), and no
    (N, R, 2) temporary at large N."""
    for x in values:
        if not math.isfinite(x):
            return False
    return True


@jit(nogil=True, ieee_division=True)  # threads: num_threads > 1; IEEE division: see jit
def env_step(stepping, active, action, obs, records, lo, hi):  # pragma: no cover - compiled
    """One env step (``stepping``) or the observation after a reset of the ``active`` formations,
    for formations lo..hi - 1 only (the others untouched).

    Compiled without the GIL: :class:`formation_env.envs.core.FormationCore` with num_threads > 1
    runs contiguous ranges in threads at once. Formations share nothing that is written
    (each one's noise, integration, layers and outputs are its own rows), so any split
    gives the same numbers as one call over all.

    Args:
        stepping: advance every formation by Ts first (else only observe ``active`` ones).
        active: (N,) bool, formations to observe when not stepping.
        action: (N, R, 2) normalised actions (read when stepping).
        obs: (N, R, D) float32 output (a new array each step: an argument, not a record).
        records: :class:`StepRecords`, read and written in place.
        lo, hi: the formations this call handles.
    Returns:
        OK or PATH_STOPPED.
    """
    cfg, robots, plans = records.config, records.robots, records.plans
    ctrl, comp, sig, out = records.control, records.compensation, records.signals, records.outputs
    world = records.world
    lo, hi = max(lo, 0), min(hi, robots.state.shape[1])
    m = max(hi - lo, 0)
    per = robots.state.shape[2]
    w = _Work(np.empty(m, np.bool_), np.empty((m, per)), np.empty((m, per)), np.empty((m, 4)), np.empty(m),
              np.empty(m), np.zeros(m, np.bool_))
    if stepping:  # the caller has checked that every action is finite
        _apply_action(lo, hi, action, cfg, robots, sig, ctrl, comp)
        _integrate(lo, hi, cfg, robots, sig)
    _measure(lo, hi, stepping, active, cfg, robots, sig, out, w)
    code = _plan(lo, hi, stepping, active, cfg, plans, robots, sig, w)
    if world.counts.shape[0] != 0:  # (zero-size: a scenario without obstacles)
        _online(lo, hi, stepping, active, cfg, plans, world, robots, sig, w)
    _control(lo, hi, stepping, active, cfg, ctrl, robots, sig, w)
    _compensate(lo, hi, stepping, active, cfg, comp, sig)
    _observe(lo, hi, stepping, active, obs, cfg, robots, sig, w)
    if cfg.obs_extra >= 0:
        _observe_world(lo, hi, stepping, active, obs, cfg, world, sig, w)
    if stepping:
        _reward_done(lo, hi, cfg, robots, sig, out, world, w)
    return code


# ---------------------------------------------------------------------- partial resets
#: restart_random's results: done, or nothing written (the caller takes the numpy path)
RESTARTED, NOT_RESTARTED = 0, 1


@jit
def restart_random(idx, records, lanes, plan_step, terms, switches, codes, cst, width, rand, nominal,
                   family):  # pragma: no cover - compiled
    """A partial reset of formations ``idx`` (distinct) of a random-plan scenario without
    obstacles in one call: the next episode's plan (the random plan's draw and
    :func:`formation_env.planning.kernels.random_plan_rows`), its q_des at t = 0, the robots
    placed by K^-1 (eq. 5) along the path heading, the simulator's episode start
    (:func:`formation_env.sim.kernels.start_episodes`), the plan rows written padded as
    PlanTable.write pads them, and the running indexes and last actions zeroed. It is what
    FormationCore.restart does in numpy for these resets (~15 small calls, ~0.4-0.8 ms per
    step at N = 4096 with ~44 resets a step): the same scalar functions in the same order,
    so the same numbers to the bit (tested against that path).

    Every check comes before any write: a plan that is not finite or whose path stops at
    t = 0 returns NOT_RESTARTED with nothing changed (the numpy path then raises its error).

    Args:
        idx: (m,) int64 formations. records: the env's StepRecords.
        lanes, plan_step: the plan draw's uniforms per formation and its step counter
            (RandomPlanSpec.draw's). terms, switches: the drawn rows' sinusoid terms and shape
            switches. codes, cst, width: RandomPlanSpec.codes, .constants, .transition [s].
        rand: Randomization.as_array(dt). nominal: (m, 3, 6) the robots' nominal theta.
        family: (m,) int64 output, the drawn family (index into the spec's families).
    """
    robots = records.robots
    if robots.state.shape[2] != 3:  # it places the paper's triangle (the caller checks too)
        return NOT_RESTARTED
    seeds, episodes = robots.seeds, robots.episodes
    m = idx.shape[0]
    u = np.empty((m, lanes))
    stream = np.uint64(STREAM_RESET)
    for j in range(m):
        uniform_row(seeds[idx[j]], episodes[idx[j]] + np.uint64(1), np.uint64(plan_step), stream, u[j])
    offset, velocity = np.empty((m, 2)), np.zeros((m, 2))
    amp, freq, phase = np.zeros((m, 2, terms)), np.zeros((m, 2, terms)), np.zeros((m, 2, terms))
    times, shapes = np.empty((m, switches)), np.empty((m, switches + 1, 3))
    random_plan_rows(u, codes, cst, family, offset, velocity, amp, freq, phase, times, shapes)
    if not (np.isfinite(offset).all() and np.isfinite(velocity).all() and np.isfinite(amp).all()
            and np.isfinite(freq).all() and np.isfinite(phase).all()):
        return NOT_RESTARTED
    transition = np.full(m, width)
    q0, rate0 = np.empty((m, 6)), np.empty((m, 6))
    pose0 = np.empty((m, 3, 3))
    for j in range(m):
        if not path_pose(offset, velocity, amp, freq, phase, j, 0.0, q0[j], rate0[j])[0]:
            return NOT_RESTARTED
        shape_point(times, shapes, transition, j, 0.0, q0[j], rate0[j])
        x = inverse(q0[j, 0], q0[j, 1], q0[j, 2], q0[j, 3], q0[j, 4], q0[j, 5])
        heading = math.pi / 2.0 - q0[j, 2]  # along the path
        for i in range(3):
            pose0[j, i, 0], pose0[j, i, 1], pose0[j, i, 2] = x[2 * i], x[2 * i + 1], heading
    restart_rows(idx, records, offset, velocity, amp, freq, phase, terms, times, shapes, switches,
                 transition, pose0, rand, nominal)
    return RESTARTED


@jit
def restart_fixed(idx, records, offset, velocity, path_terms, times, shapes, transition, pose0, rand,
                  nominal):  # pragma: no cover - compiled
    """A partial reset of formations ``idx`` (distinct) to a fixed plan (every formation and
    episode the same analytic plan: ``paper``, the test scenarios without random paths) in
    one call: the plan's row as the plan table holds it, already padded to its widths
    (offset, velocity (2,), path_terms (3, 2, K), times (M,), shapes (M + 1, 3),
    transition [s]), the robots' nominal start pose0 (R, 3) (K^-1 of q_des(0) along the path
    heading, the same for every formation), the simulator's episode start, the running
    indexes and last actions zeroed: what FormationCore.restart's numpy path writes for
    these resets (~20 small numpy calls), the same numbers to the bit (tested against it).

    Returns NOT_RESTARTED with nothing written if the row's widths or robots, or nominal's
    rows, do not fit the records (the caller then takes the numpy path). rand as
    restart_random's; nominal (>= m, R, 6): row j is formation idx[j]'s.
    """
    robots, plans = records.robots, records.plans
    k_all, m_all = plans[2].shape[3], plans[3].shape[1]
    m = idx.shape[0]
    r = pose0.shape[0]
    if path_terms.shape[2] != k_all or times.shape[0] != m_all or shapes.shape[0] != m_all + 1 \
            or r != robots.state.shape[2] or nominal.shape[0] < m or nominal.shape[1] != r:
        return NOT_RESTARTED  # (no bounds checks in the compiled loops: refuse what does not fit)
    offset_m, velocity_m = np.empty((m, 2)), np.empty((m, 2))
    amp, freq, phase = np.empty((m, 2, k_all)), np.empty((m, 2, k_all)), np.empty((m, 2, k_all))
    times_m, shapes_m = np.empty((m, m_all)), np.empty((m, m_all + 1, 3))
    pose_m = np.empty((m, r, 3))
    for j in range(m):
        offset_m[j], velocity_m[j] = offset, velocity
        amp[j], freq[j], phase[j] = path_terms[0], path_terms[1], path_terms[2]
        times_m[j], shapes_m[j], pose_m[j] = times, shapes, pose0
    restart_rows(idx, records, offset_m, velocity_m, amp, freq, phase, k_all, times_m, shapes_m, m_all,
                 np.full(m, transition), pose_m, rand, nominal)
    return RESTARTED


@jit
def restart_rows(idx, records, offset, velocity, amp, freq, phase, terms, times, shapes, switches,
                 transition, pose0, rand, nominal):  # pragma: no cover - compiled
    """The writes of a partial reset of formations ``idx`` whose next episodes start at pose0
    (m, R, 3) and follow the plan rows (offset, velocity (m, 2), amp, freq, phase (m, 2,
    terms), times (m, switches), shapes (m, switches + 1, 3), transition (m,) [s]): the
    episode counters and Delta, the simulator's episode start
    (:func:`formation_env.sim.kernels.start_episodes`), the plan rows written padded as
    PlanTable.write pads them (zero-amplitude terms, +inf switches repeating the last
    shape), the trajectory-table index, running indexes and last actions zeroed."""
    robots, plans, out, sig = records.robots, records.plans, records.outputs, records.signals
    seeds, episodes, delta = robots.seeds, robots.episodes, robots.delta
    m, r = idx.shape[0], pose0.shape[1]
    for j in range(m):
        n = idx[j]
        episodes[n] += np.uint64(1)
        for i in range(r):
            delta[n, i, 0], delta[n, i, 1] = 0.0, 0.0
    start_episodes(idx, seeds, episodes, pose0, np.zeros((m, r, 2)), nominal, rand, robots.state,
                   robots.theta, robots.payload_at, robots.payload_factor, robots.coef, robots.steps)
    p_offset, p_velocity, p_terms, p_times, p_shapes, p_transition, _, index, _ = plans
    k_all, m_all = p_terms.shape[3], p_times.shape[1]
    prev_a = sig.prev_action
    for j in range(m):
        n = idx[j]
        for c in range(2):
            p_offset[n, c], p_velocity[n, c] = offset[j, c], velocity[j, c]
            for k in range(k_all):  # zero-amplitude padding, as SinusoidPath.padded
                inside = k < terms
                p_terms[0, n, c, k] = amp[j, c, k] if inside else 0.0
                p_terms[1, n, c, k] = freq[j, c, k] if inside else 0.0
                p_terms[2, n, c, k] = phase[j, c, k] if inside else 0.0
        for s in range(m_all):  # +inf switches repeating the last shape, as ShapeSchedule.padded
            p_times[n, s] = times[j, s] if s < switches else np.inf
        for s in range(m_all + 1):
            for c in range(3):
                p_shapes[n, s, c] = shapes[j, min(s, switches), c]
        p_transition[n] = transition[j]
        index[n, 0], index[n, 1] = -1, 0
        out.iae_p[n] = out.iae_s[n] = out.itae_p[n] = out.itae_s[n] = 0.0
        out.sse_p[n] = out.sse_s[n] = out.effort[n] = 0.0
        for i in range(r):
            prev_a[n, i, 0], prev_a[n, i, 1] = 0.0, 0.0
