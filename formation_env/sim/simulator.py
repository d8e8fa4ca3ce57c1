"""Batched robot-layer simulator: N formations x R robots (3 by default), RK4 under a zero-order hold.

One env-step advances every robot of every formation by one control period ``dt``
(default Ts = 0.1 s, the Pioneer's 100 ms cycle). N = 1 runs the same code as N = 65,536.

Randomness is counter-based (:mod:`formation_env.sim.rng`): formation k of a batch seeded
``s`` owns seed ``s + k``, and each of its episodes draws from (seed, episode, step), so
results are bit-identical for any batch size and any order of partial resets.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from formation_env.errors import ConfigError, InputError
from formation_env.geometry import wrap_angle
from formation_env.robot.dynamics import coefficients, rk4_step
from formation_env.robot.params import PRESETS, RobotParams, preset_theta, validate_theta
from formation_env.sim import rng
from formation_env.sim.constants import DEFAULT_NOISE_METHOD, PAYLOAD_THETA_INDICES, STREAM_ROBOTS
from formation_env.sim.rng import entropy_seed, formation_keys, seed_key
from formation_env.validation import as_finite_array, config_int, config_real

__all__ = ["PAYLOAD_THETA_INDICES", "BatchSimulator", "Randomization"]


def _pair(value: Sequence[float], name: str, n: int) -> tuple[float, ...]:
    try:
        items = tuple(value)
    except TypeError:
        items = ()
    if len(items) != n:
        raise ConfigError(f"Randomization.{name} needs {n} finite values >= 0, got {value!r}")
    return tuple(config_real(v, f"Randomization.{name}[{i}]", low=0.0) for i, v in enumerate(items))


def _robot_sets(value: object) -> tuple[tuple[str, ...], ...]:
    """Randomization.robot_sets as a tuple of name tuples (a bare name: a set of one)."""
    if isinstance(value, str) or not isinstance(value, (list, tuple)):
        raise ConfigError(f"Randomization.robot_sets must be a list of robot sets (a preset name or one "
                          f"per robot), got {value!r}")
    out = []
    for k, entry in enumerate(value):
        names = (entry,) if isinstance(entry, str) else tuple(entry) if isinstance(entry, (list, tuple)) \
            else None
        if not names or not all(isinstance(n, str) for n in names):
            raise ConfigError(f"Randomization.robot_sets[{k}] must be a preset name or a list of them, "
                              f"got {entry!r}")
        unknown = [n for n in names if n not in PRESETS]
        if unknown:
            raise ConfigError(f"Randomization.robot_sets[{k}]: unknown robot preset {unknown[0]!r}; known: "
                              f"{', '.join(sorted(PRESETS))}")
        out.append(names)
    return tuple(out)


@dataclass(frozen=True)
class Randomization:
    """Per-episode domain randomisation of the robot layer (all off by default).

    Attributes:
        theta_scale: each th_j of each robot is multiplied by U(1 - s, 1 + s) (s in [0, 1)).
        payload_prob: probability that a payload event happens in an episode.
        payload_time: (lo, hi) [s]: the event time is U(lo, hi).
        payload_scale: (lo, hi): the factor applied to th1, th2, th3, th5 at the event.
        pose_noise: std of the measured (x [m], y [m], psi [rad]) noise, Gaussian.
        vel_noise: std of the measured (u [m/s], w [rad/s]) noise, Gaussian.
        init_offset: std of the initial (x [m], y [m], psi [rad]) offsets, Gaussian.
        robot_sets: robots the episodes drive instead of the simulator's own: each episode
            draws one set uniformly (from (seed, episode) on STREAM_ROBOTS) as its nominal
            theta, which ``theta_scale`` then scales. A set is one preset name of
            :data:`formation_env.robot.PRESETS` (every robot alike) or one name per robot
            (a mixed formation). Only theta changes: the point of interest a and the
            actuator limits stay the simulator's robot's. () (default): the robot's theta.
    """

    theta_scale: float = 0.0
    payload_prob: float = 0.0
    payload_time: tuple[float, float] = (20.0, 40.0)
    payload_scale: tuple[float, float] = (1.3, 1.6)
    pose_noise: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vel_noise: tuple[float, float] = (0.0, 0.0)
    init_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    robot_sets: tuple[str | tuple[str, ...], ...] = ()

    def __post_init__(self) -> None:
        for name in ("theta_scale", "payload_prob"):
            object.__setattr__(self, name, config_real(getattr(self, name), f"Randomization.{name}"))
        if not 0.0 <= self.theta_scale < 1.0:
            raise ConfigError(f"Randomization.theta_scale must be in [0, 1), got {self.theta_scale}")
        if not 0.0 <= self.payload_prob <= 1.0:
            raise ConfigError(f"Randomization.payload_prob must be in [0, 1], got {self.payload_prob}")
        for name, n in (("payload_time", 2), ("payload_scale", 2), ("pose_noise", 3),
                        ("vel_noise", 2), ("init_offset", 3)):
            object.__setattr__(self, name, _pair(getattr(self, name), name, n))
        for name in ("payload_time", "payload_scale"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ConfigError(f"Randomization.{name} needs lo <= hi, got {(lo, hi)}")
        if self.payload_scale[0] <= 0:
            raise ConfigError("Randomization.payload_scale must be > 0")
        object.__setattr__(self, "robot_sets", _robot_sets(self.robot_sets))
        # asked every step: computed once
        object.__setattr__(self, "_has_noise", any(self.pose_noise) or any(self.vel_noise))

    @property
    def has_noise(self) -> bool:
        return self._has_noise

    def robot_theta(self, seeds: np.ndarray, episodes: np.ndarray, num_robots: int) -> np.ndarray | None:
        """The nominal theta (m, R, 6) of the episodes (seeds, episodes: (m,) uint64) from
        :attr:`robot_sets`, or None without robot sets. ConfigError if a set names another
        number of robots than R."""
        if not self.robot_sets:
            return None
        return self.robot_table(num_robots)[self.robot_set_index(seeds, episodes)]

    def robot_set_index(self, seeds: np.ndarray, episodes: np.ndarray) -> np.ndarray:
        """Which of :attr:`robot_sets` the episodes drive, (m,) int64 (one uniform each)."""
        u = rng.uniform(seeds, episodes, 0, STREAM_ROBOTS, 1)[:, 0]
        return np.minimum((u * len(self.robot_sets)).astype(np.int64), len(self.robot_sets) - 1)

    def robot_table(self, num_robots: int) -> np.ndarray:
        """The robot sets' theta, (sets, R, 6); ConfigError if a set names another number
        of robots than R."""
        table = np.empty((len(self.robot_sets), num_robots, 6))
        for k, names in enumerate(self.robot_sets):
            if len(names) not in (1, num_robots):
                raise ConfigError(f"Randomization.robot_sets[{k}] names {len(names)} robots; the simulator "
                                  f"has {num_robots} (give 1 name or {num_robots})")
            table[k] = [preset_theta(n) for n in (names * num_robots if len(names) == 1 else names)]
        return table

    def as_array(self, dt: float) -> np.ndarray:
        """[theta_scale, payload_prob, payload_time (2), payload_scale (2), init_offset (3),
        dt]: the reset kernel's input (formation_env.robot.kernels.start_episodes)."""
        return np.array([self.theta_scale, self.payload_prob, *self.payload_time, *self.payload_scale,
                         *self.init_offset, dt])


@dataclass
class _Episode:
    """Per-formation bookkeeping (arrays of shape (N,) unless noted)."""

    seed: np.ndarray  # uint64 formation seed
    episode: np.ndarray  # uint64 episode counter
    step: np.ndarray  # int64 steps since reset
    theta: np.ndarray  # (N, R, 6) current true theta
    payload_at: np.ndarray  # step index of the payload event (-1: none)
    payload_factor: np.ndarray  # factor applied at the event
    delta: np.ndarray  # (N, R, 2) additive uncertainty Delta of eq. 8


class BatchSimulator:
    """N formations of R unicycles (R = robot.num_robots; 3 by default) with the
    velocity-input dynamics of eq. 8. The robots' dynamics are independent of each other.

    Args:
        num_formations: N >= 1.
        robot: nominal physical parameters (theta per robot, a, actuator limits).
        dt: control period Ts [s] (zero-order hold of v_ref).
        substeps: RK4 substeps per control period.
        randomization: per-episode domain randomisation.
        noise_method: how the sensor noise's normals are drawn: "ziggurat" (the default) or
            "box-muller" (~6x costlier; the default, and so the numbers, up to commit 598ff52);
            :data:`formation_env.sim.rng.NOISE_METHODS`.

    State layout (components, each (N, R)): x, y [m] of the point of interest, psi [rad]
    (wrapped to [-pi, pi)), u [m/s], w [rad/s].
    """

    def __init__(
        self,
        num_formations: int,
        robot: RobotParams | None = None,
        dt: float = 0.1,
        substeps: int = 4,
        randomization: Randomization | None = None,
        noise_method: str = DEFAULT_NOISE_METHOD,
    ) -> None:
        if isinstance(num_formations, bool) or not isinstance(num_formations, (int, np.integer)) \
                or num_formations < 1:
            raise ConfigError(f"num_formations must be an int >= 1, got {num_formations!r}")
        self.num_formations = int(num_formations)
        if not isinstance(robot, (RobotParams, type(None))):
            raise ConfigError(f"robot must be a RobotParams, got {type(robot).__name__}")
        if not isinstance(randomization, (Randomization, type(None))):
            raise ConfigError(f"randomization must be a Randomization, got {type(randomization).__name__}")
        self.robot = robot or RobotParams()
        self.dt = config_real(dt, "dt", low=0.0, strict=True)  # [s]
        self.substeps = config_int(substeps, "substeps")
        self.randomization = randomization or Randomization()
        self.randomization.robot_table(self.num_robots)
        if noise_method not in rng.NOISE_METHODS:
            raise ConfigError(f"unknown noise_method {noise_method!r}; known: "
                              f"{', '.join(rng.NOISE_METHODS)}")
        #: how the sensor noise's normals are drawn (rng.NOISE_METHODS); the env step reads it too
        self.noise_method = noise_method
        lim = self.robot.limits
        self._limits = np.array([lim.u_max, lim.w_max, lim.du_max, lim.dw_max])
        n = self.num_formations
        r = self.num_robots
        self._state = np.zeros((5, n, r))
        self._trig = np.zeros((2, n, r))  # the integrator's heading cos/sin (scratch)
        # copies (writeable, C-contiguous for any N; at N = 1 ascontiguousarray kept the read-only view)
        self._a = np.broadcast_to(self.robot.a, (n, r)).copy()
        self._ref_max = np.broadcast_to(self.robot.ref_max, (n, r, 2)).copy()
        self._ep = _Episode(
            seed=np.zeros(n, np.uint64),
            episode=np.zeros(n, np.uint64),
            step=np.zeros(n, np.int64),
            theta=np.broadcast_to(self.robot.theta, (n, r, 6)).copy(),
            payload_at=np.full(n, -1, np.int64),
            payload_factor=np.ones(n),
            delta=np.zeros((n, r, 2)),
        )
        self._coef = coefficients(self._ep.theta)
        self._events_pending = False
        self._reset_done = False

    # ------------------------------------------------------------------ state views
    @property
    def num_robots(self) -> int:
        """R, the robots per formation (``robot.num_robots``)."""
        return self.robot.num_robots

    @property
    def t(self) -> np.ndarray:
        """(N,) time since each formation's reset [s] (steps * dt, so it never drifts)."""
        return self._ep.step * self.dt

    @property
    def step_count(self) -> np.ndarray:
        """(N,) control periods since each formation's reset."""
        return self._ep.step.copy()

    @property
    def pose(self) -> np.ndarray:
        """(N, R, 3) true [x, y, psi] of each robot's point of interest [m, m, rad]."""
        return np.moveaxis(self._state[0:3], 0, -1).copy()

    @property
    def velocity(self) -> np.ndarray:
        """(N, R, 2) true [u, w] of each robot [m/s, rad/s]."""
        return np.moveaxis(self._state[3:5], 0, -1).copy()

    @property
    def positions(self) -> np.ndarray:
        """(N, 2 R) x = [x1 y1 x2 y2 ...] ([x1 y1 x2 y2 x3 y3] as used by
        :mod:`formation_env.geometry` for the triangle) [m]."""
        return np.stack([self._state[0], self._state[1]], axis=-1).reshape(self.num_formations, -1)

    @property
    def theta(self) -> np.ndarray:
        """(N, R, 6) the true current dynamic parameters (after randomisation and events)."""
        return self._ep.theta.copy()

    @property
    def seeds(self) -> np.ndarray:
        """(N,) the formations' seeds (uint64)."""
        return self._ep.seed.copy()

    @property
    def episodes(self) -> np.ndarray:
        """(N,) how many times each formation was reset, minus one."""
        return self._ep.episode.copy()

    # ------------------------------------------------------------------ reset
    def _indices(self, indices: Sequence[int] | np.ndarray | None) -> np.ndarray:
        if indices is None:
            return np.arange(self.num_formations)
        idx = np.asarray(indices)
        if idx.dtype == bool:
            if idx.shape != (self.num_formations,):
                raise InputError(f"boolean indices must have shape ({self.num_formations},)")
            return np.flatnonzero(idx)
        if idx.size and idx.dtype.kind not in "iu":  # 0.5 would silently become formation 0
            raise InputError(f"indices must be integers or a boolean mask, got dtype {idx.dtype}")
        # int64, C-contiguous and writeable (one compiled signature for the kernels); a copy
        # only where needed (flatnonzero's: none)
        idx = np.require(idx.astype(np.int64, copy=False).reshape(-1), requirements=["C", "W"])
        if idx.size and (idx.min() < 0 or idx.max() >= self.num_formations):
            raise InputError(f"indices must lie in [0, {self.num_formations}), got {idx}")
        # increasing (np.flatnonzero's, the auto-resets' every step): distinct without a sort
        if idx.size > 1 and not (idx[1:] > idx[:-1]).all() and np.unique(idx).size != idx.size:
            raise InputError(f"indices must be distinct, got {idx}")
        return idx

    def reset(
        self,
        initial_pose: np.ndarray,
        seed: int | Sequence[int] | np.ndarray | None = None,
        indices: Sequence[int] | np.ndarray | None = None,
        initial_velocity: np.ndarray | None = None,
        theta: np.ndarray | None = None,
        delta: np.ndarray | None = None,
    ) -> None:
        """Start new episodes for some (default: all) formations.

        Args:
            initial_pose: (R, 3) or (len(indices), R, 3) nominal [x, y, psi] per robot,
                before the randomised offsets.
            seed: int s (formation k gets s + k, k its index in the batch), one seed per
                reset formation, or None. A formation reset without a seed continues its
                own stream (next episode). Before the first seeded reset, None draws
                entropy.
            indices: formations to reset (ints or a bool mask); default all.
            initial_velocity: (R, 2) or (len(indices), R, 2) [u, w]; default 0.
            theta: nominal (R, 6) or (len(indices), R, 6) parameters; default robot.theta.
            delta: additive uncertainty Delta of eq. 8, (R, 2) or (len, R, 2); default 0.
        """
        idx = self._indices(indices)
        m = idx.size
        if m == 0:
            return
        # everything is validated before anything changes: a rejected reset changes nothing
        if isinstance(seed, np.ndarray) and seed.ndim == 0:
            seed = seed.item()
        if seed is None:
            keys = None
        elif isinstance(seed, (list, tuple, np.ndarray)):
            keys = np.array([seed_key(s) for s in np.asarray(seed, dtype=object).reshape(-1)], np.uint64)
            if np.ndim(seed) != 1 or keys.shape != (m,):
                raise InputError(f"seed must be an int >= 0 or {m} ints >= 0, got shape {np.shape(seed)}")
        else:
            keys = formation_keys(seed, idx)
        r = self.num_robots
        pose = self._per_formation(initial_pose, (r, 3), m, "initial_pose")
        vel = (np.zeros((m, r, 2)) if initial_velocity is None
               else self._per_formation(initial_velocity, (r, 2), m, "initial_velocity"))
        if theta is None:  # the robot's theta (validated when it was made) or a robot set's
            nominal = np.broadcast_to(self.robot.theta, (m, r, 6))
        else:
            nominal = self._per_formation(theta, (r, 6), m, "theta")
            validate_theta(nominal)
        new_delta = 0.0 if delta is None else self._per_formation(delta, (r, 2), m, "delta")
        if theta is None:
            self.randomization.robot_table(r)  # a robot set of the wrong size fails here, not midway
        ep = self._ep
        if keys is not None:
            ep.seed[idx] = keys
            ep.episode[idx] = 0
        elif not self._reset_done:
            ep.seed[idx] = formation_keys(entropy_seed(), idx)
            ep.episode[idx] = 0
        else:
            ep.episode[idx] += np.uint64(1)
        self._reset_done = True
        ep.delta[idx] = new_delta
        r = self.randomization
        if theta is None and r.robot_sets:  # validated with num_robots before anything changed
            nominal = r.robot_theta(ep.seed[idx], ep.episode[idx], self.num_robots)
        from formation_env.sim.kernels import start_episodes

        start_episodes(idx, ep.seed, ep.episode, pose, vel, nominal, r.as_array(self.dt), self._state,
                       ep.theta, ep.payload_at, ep.payload_factor, self._coef, ep.step)
        self._after_start()

    def _after_start(self) -> None:
        """The payload-event flag after episodes were started (here or by the env's compiled
        restart)."""
        from formation_env.sim.kernels import any_pending

        self._events_pending = any_pending(self._ep.payload_at)

    @staticmethod
    def _per_formation(value: np.ndarray, shape: tuple[int, ...], m: int, name: str) -> np.ndarray:
        arr = as_finite_array(value, name)
        if arr.shape == shape:
            return np.broadcast_to(arr, (m, *shape))
        if arr.shape != (m, *shape):
            raise InputError(f"{name} must have shape {shape} or {(m, *shape)}, got {arr.shape}")
        return arr

    def _refresh_coefficients(self) -> None:
        self._coef = coefficients(self._ep.theta)

    # ------------------------------------------------------------------ step
    def step(self, v_ref: np.ndarray, delta: np.ndarray | None = None) -> None:
        """Advance every formation by one control period.

        Args:
            v_ref: (N, R, 2) velocity references [u_ref (m/s), w_ref (rad/s)], held
                constant over the period (zero-order hold).
            delta: optional (N, R, 2) extra uncertainty Delta of eq. 8 for this period,
                added to the per-episode one.
        """
        if not self._reset_done:
            raise RuntimeError("call reset() before step()")
        n = self.num_formations
        v_ref = np.asarray(v_ref, dtype=np.float64)
        if v_ref.shape != (n, self.num_robots, 2):
            raise InputError(f"v_ref must have shape ({n}, {self.num_robots}, 2), got {v_ref.shape}")
        if not np.isfinite(v_ref).all():
            raise InputError("v_ref contains NaN or inf")
        self.apply_events()
        ep = self._ep
        total = ep.delta if delta is None else ep.delta + as_finite_array(delta, "delta")
        rk4_step(self._state, v_ref, self._ref_max, total, self._coef, self._a, self.dt,
                 self.substeps, self._limits, self._trig)
        ep.step += 1

    def apply_events(self) -> None:
        """Apply the payload events due at this step (before it is integrated)."""
        ep = self._ep
        if not self._events_pending:
            return
        events = ep.step == ep.payload_at
        if events.any():
            sel = np.flatnonzero(events)
            robots = range(self.num_robots)
            ep.theta[np.ix_(sel, robots, PAYLOAD_THETA_INDICES)] *= ep.payload_factor[sel, None, None]
            self._refresh_coefficients()
        self._events_pending = bool(np.any(ep.payload_at > ep.step))

    @property
    def diverged(self) -> np.ndarray:
        """(N,) True where a formation's state is no longer finite (an unstable closed loop
        without actuator limits can overflow); such a formation must be reset."""
        return ~np.isfinite(self._state).all(axis=(0, 2))

    # ------------------------------------------------------------------ sensors
    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured (pose (N, R, 3), velocity (N, R, 2)): the true state plus sensor noise.

        The noise of a formation depends only on its (seed, episode, step), so calling
        measure() twice in one step returns the same numbers.
        """
        pose, vel = self.pose, self.velocity
        noise = self.measurement_noise()
        if noise is not None:
            pose = pose + noise[..., :3]
            pose[..., 2] = wrap_angle(pose[..., 2])
            vel = vel + noise[..., 3:]
        return pose, vel

    def measurement_noise(self) -> np.ndarray | None:
        """(N, R, 5) sensor noise [x, y, psi, u, w] of the current step (each formation's
        (seed, episode, step)), or None without noise; normals by :attr:`noise_method`. The
        env step draws the same numbers inside its kernel."""
        r = self.randomization
        if not r.has_noise:
            return None
        ep = self._ep
        robots = self.num_robots
        z = rng.sensor_normal(ep.seed, ep.episode, ep.step, 5 * robots, self.noise_method)  # 5 per robot
        z = z.reshape(-1, robots, 5)
        return z * np.array([*r.pose_noise, *r.vel_noise])
