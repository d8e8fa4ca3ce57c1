"""The paper's multi-layer scheme (Fig. 1) as one policy: planning -> control layer (eq. 6)
-> J^-1 and K_r^-1 (eq. 2) -> dynamic compensation (eqs. 9-10) -> robots.

Each layer is a separate object; the stack only wires them. v_d_dot, which eq. 9 needs and
the paper does not define, is the backward difference of v_d over one control period (the
causal estimate a robot's controller can compute), clipped to the actuator's acceleration
limits (a larger v_d_dot cannot be followed, and a desired-shape step would otherwise put an
impulse of size dv_d/Ts into H^ v_d_dot and into the adaptation regressor). It is 0 on
the first step after a reset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_env import geometry
from formation_env.compensation.compensators import Compensator
from formation_env.control import kernels as _kernels
from formation_env.control.law import FormationController, formation_error, robot_velocities
from formation_env.geometry import NUM_ROBOTS

__all__ = ["LayerSignals", "MultiLayerController", "VelocityDifferentiator"]


class VelocityDifferentiator:
    """Backward difference of v_d (N, R, 2) per control period, clipped to +-clip.

    R (robots per formation) is the last v_d's (before any: ``num_robots``, default 3); a
    v_d of another shape starts the history afresh."""

    def __init__(self, dt: float, clip: tuple[float, float] = (np.inf, np.inf),
                 num_robots: int = NUM_ROBOTS) -> None:
        self.dt = float(dt)
        self.clip = np.asarray(clip, dtype=np.float64)
        self.num_robots = int(num_robots)
        self._prev: np.ndarray | None = None

    def reset(self, num_formations: int, indices: np.ndarray | None = None,
              num_robots: int | None = None) -> None:
        robots = self.num_robots if num_robots is None else int(num_robots)
        if indices is None or self._prev is None or self._prev.shape[:2] != (num_formations, robots):
            self._prev = np.full((num_formations, robots, 2), np.nan)
        else:
            self._prev[indices] = np.nan
        self.num_robots = robots

    @property
    def previous(self) -> np.ndarray | None:
        """(N, R, 2) the last v_d (NaN after a reset); updated in place by each call."""
        return self._prev

    def __call__(self, v_d: np.ndarray) -> np.ndarray:
        v_d = np.ascontiguousarray(v_d, dtype=np.float64)
        if self._prev is None or self._prev.shape != v_d.shape:
            self.reset(v_d.shape[0], num_robots=v_d.shape[1])
        rate = np.empty_like(v_d)
        _kernels.differentiate_batch(v_d, self._prev, self.dt, self.clip, rate)
        return rate


@dataclass
class LayerSignals:
    """What each layer produced on the last call (for logs, plots and RL observations)."""

    q: np.ndarray  # (N, 2R) measured formation pose and shape (2R = 6: the paper's triangle)
    q_des: np.ndarray  # (N, 2R)
    q_des_dot: np.ndarray  # (N, 2R)
    q_err: np.ndarray  # (N, 2R) q_des - q, psi wrapped
    q_dot_ref: np.ndarray  # (N, 2R) eq. 6
    v_d: np.ndarray  # (N, R, 2) desired robot velocities
    v_d_dot: np.ndarray  # (N, R, 2)
    v_ref: np.ndarray  # (N, R, 2) sent to the robots


class MultiLayerController:
    """The paper's controller for N formations, swappable at every layer.

    Args:
        plan: planning layer, ``plan(t) -> (q_des, q_des_dot)`` for t of shape (N,).
        control: formation controller (eq. 6).
        compensator: compensation layer (none, fixed, adaptive, or a learned one).
        a: (R,) point-of-interest offsets [m] (the K_r^-1 blocks; R = 3: the paper's triangle,
            more: the plan's q_des has 2R entries, see formation_env.control.law).
        dt: control period Ts [s].
        accel_clip: bound on |v_d_dot| ([m/s^2, rad/s^2]); default: no bound.
    """

    def __init__(
        self,
        plan,
        control: FormationController,
        compensator: Compensator,
        a: np.ndarray,
        dt: float = 0.1,
        accel_clip: tuple[float, float] = (np.inf, np.inf),
    ) -> None:
        self.plan = plan
        self.control = control
        self.compensator = compensator
        self.a = np.asarray(a, dtype=np.float64)
        self.dt = float(dt)
        # one history row per robot (R from the offsets a, one per robot)
        robots = self.a.shape[-1] if self.a.ndim else NUM_ROBOTS
        self.differentiator = VelocityDifferentiator(dt, accel_clip, robots)
        self.last: LayerSignals | None = None

    @classmethod
    def for_robot(cls, plan, kappa: tuple[float, ...], compensator: Compensator, robot, dt: float,
                  clip_vd_dot: bool = True) -> MultiLayerController:
        """The stack for ``robot`` (a RobotParams): its offsets a, and v_d_dot clipped to its
        acceleration limits unless ``clip_vd_dot`` is False."""
        lim = robot.limits
        clip = (lim.du_max, lim.dw_max) if clip_vd_dot else (np.inf, np.inf)
        return cls(plan, FormationController(tuple(kappa)), compensator, robot.a, dt, accel_clip=clip)

    def reset(self, num_formations: int, indices: np.ndarray | None = None) -> None:
        """Start new episodes: clears v_d history and re-initialises the compensator."""
        self.differentiator.reset(num_formations, indices)
        self.compensator.reset(num_formations, indices)

    def desired_velocities(self, t: np.ndarray, pose: np.ndarray) -> LayerSignals:
        """Run planning, control layer and conversion (everything above compensation)."""
        r = pose.shape[1]  # R robots: the triangle's x of eqs. 3-5, then the followers'
        x = pose[..., :2].reshape(pose.shape[0], 2 * r)
        q = geometry.forward(x, check=False) if r == NUM_ROBOTS else geometry.forward_n(x, check=False)
        q_des, q_des_dot = self.plan(t)
        q_dot_ref = self.control(q, q_des, q_des_dot)
        v_d = robot_velocities(q, q_dot_ref, pose[..., 2], self.a)
        v_d_dot = self.differentiator(v_d)
        return LayerSignals(q, q_des, q_des_dot, formation_error(q_des, q), q_dot_ref, v_d, v_d_dot,
                            np.zeros_like(v_d))

    def __call__(self, t: np.ndarray, pose: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """v_ref (N, R, 2) from time t (N,) [s], measured pose (N, R, 3) and velocity (N, R, 2)."""
        sig = self.desired_velocities(t, pose)
        sig.v_ref = self.compensator(sig.v_d, sig.v_d_dot, velocity, self.dt)
        self.last = sig
        return sig.v_ref
