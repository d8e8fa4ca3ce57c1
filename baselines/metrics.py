"""Performance indexes of Table I: IAE and ITAE of the formation pose and shape errors.

The paper does not print its formula. Default (``metric="norm"``), as the same group's later
formation code: IAE = sum_k Ts ||e_k||, ITAE = sum_k t_k Ts ||e_k||, with e the 3-vector
error of P_F = (xF, yF, psiF) or S_F = (pF, qF, betaF) (m and rad mixed, unweighted).
``metric="abs"``: the per-component sum sum_k Ts sum_j |e_kj| (the other form that code keeps).
"""

from __future__ import annotations

import numpy as np

from formation_env.errors import ConfigError

__all__ = ["METRICS", "performance_indexes"]

METRICS = ("norm", "abs")


def performance_indexes(
    t: np.ndarray, q_err: np.ndarray, dt: float, metric: str = "norm"
) -> dict[str, float]:
    """IAE_P, IAE_S, ITAE_P, ITAE_S of a run.

    Args:
        t: (K,) sample times [s]; q_err: (..., K, 6) errors q_des - q (psi wrapped);
        dt: sample period Ts [s]; metric: "norm" or "abs" (see module docstring).
    Returns floats for a single run, arrays (...) for a batch.
    """
    if metric not in METRICS:
        raise ConfigError(f"unknown metric {metric!r}; known: {', '.join(METRICS)}")
    q_err = np.asarray(q_err, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if metric == "norm":
        e_p, e_s = np.linalg.norm(q_err[..., :3], axis=-1), np.linalg.norm(q_err[..., 3:], axis=-1)
    else:
        e_p, e_s = np.abs(q_err[..., :3]).sum(-1), np.abs(q_err[..., 3:]).sum(-1)
    out = {
        "IAE_P": dt * e_p.sum(-1),
        "IAE_S": dt * e_s.sum(-1),
        "ITAE_P": dt * (t * e_p).sum(-1),
        "ITAE_S": dt * (t * e_s).sum(-1),
    }
    return {k: (float(v) if np.ndim(v) == 0 else v) for k, v in out.items()}
