"""Robot layer physics: unicycle kinematics (eq. 1) + velocity-input dynamics (eq. 8), RK4.

State of one robot: ``[x, y, psi, u, w]``: the point of interest h = (x, y) [m], heading
psi [rad], linear velocity u [m/s], angular velocity w [rad/s]. Input: the velocity
references ``v_ref = [u_ref, w_ref]`` sent to the robot's servos, held constant over a
control period (zero-order hold). Eq. 8, ``H dv/dt + C(v) v + F(v) v + Delta = v_ref``,
solved for dv/dt:

    du/dt = (th3 w^2 - th4 u + u_ref - Delta_u) / th1
    dw/dt = (-th5 u w - th6 w + w_ref - Delta_w) / th2

Actuator limits: the servo clips the references to ref_max = [u_max th4, w_max th6] (the
references that hold the top speeds; see RobotParams.ref_max), the accelerations are
clipped, and the velocities are kept inside their bounds (an acceleration pushing a
velocity past its bound is zeroed, then the state is clipped).

The integrator is one numba kernel over all robots, stepping blocks of 64 robots through
each RK4 substep together (see formation_env.robot.kernels.BLOCK): at N = 1 a numpy version
spends ~99% of its time in ~400 small-array calls per step, at large N it spends it on
temporaries (benchmarks/sim_throughput.py compares); the kernel is the only implementation.
"""

from __future__ import annotations

import numpy as np

__all__ = ["coefficients", "rk4_step"]


def coefficients(theta: np.ndarray) -> np.ndarray:
    """Eq. 8 rearranged: (..., 6) theta to (..., 6) coefficients
    [1/th1, th3/th1, th4/th1, 1/th2, th5/th2, th6/th2] (units 1/s, m/rad^2, 1/s, 1/s, 1/m, 1/s)."""
    from formation_env.robot.kernels import coefficients_batch

    theta = np.ascontiguousarray(theta, dtype=np.float64)
    out = np.empty(theta.shape)
    coefficients_batch(theta.reshape(-1, 6), out.reshape(-1, 6))
    return out


def rk4_step(
    state: np.ndarray,
    v_ref: np.ndarray,
    ref_max: np.ndarray,
    delta: np.ndarray,
    coef: np.ndarray,
    a: np.ndarray,
    dt: float,
    substeps: int,
    limits: np.ndarray,
    trig: np.ndarray | None = None,
) -> None:
    """Advance ``state`` in place by ``dt`` [s] with ``substeps`` classic RK4 steps.

    Args:
        state: (5, N, R) float64 C-contiguous components [x, y, psi, u, w]; psi comes back
            wrapped to [-pi, pi) (it is continuous inside the step).
        v_ref: (N, R, 2) references [u_ref, w_ref], held over the step.
        ref_max: (N, R, 2) servo limits on |u_ref|, |w_ref| (inf: none); see RobotParams.ref_max.
        delta: (N, R, 2) additive uncertainty Delta of eq. 8.
        coef: (N, R, 6) from :func:`coefficients`.
        a: (N, R) point-of-interest offsets [m].
        limits: (4,) [u_max, w_max, du_max, dw_max] (inf disables one).
        trig: optional (2, N, R) output, cos and sin of the new headings (else a scratch).
    """
    from formation_env.robot.kernels import rk4_inplace

    if state.dtype != np.float64 or not state.flags.c_contiguous:
        raise ValueError("state must be a C-contiguous float64 array (it is updated in place)")
    m = state.shape[1] * state.shape[2]  # the kernel sees the robots as one flat axis (views)
    rk4_inplace(state.reshape(5, m), v_ref.reshape(m, 2), ref_max.reshape(m, 2), delta.reshape(m, 2),
                coef.reshape(m, 6), a.reshape(m), float(dt), int(substeps), limits,
                np.empty((2, m)) if trig is None else trig.reshape(2, m))
