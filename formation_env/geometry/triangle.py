"""The paper's triangle formation: forward/inverse kinematics (eqs. 3-5) and their Jacobians.

Conventions (the paper, Section III-A, Fig. 2):

* ``x = [x1 y1 x2 y2 x3 y3]`` are the robots' points of interest [m], shape (..., 6).
* ``q = [xF yF psiF pF qF betaF]``: centroid [m], heading psiF [rad], distances
  pF = |R1R2| and qF = |R1R3| [m], and the angle betaF = R2^R1R3 [rad] (eqs. 3-4).
* psiF follows eq. 3, ``psiF = atan2(2/3 x1 - 1/3 (x2+x3), 2/3 y1 - 1/3 (y2+y3))``: the
  direction from the centroid to R1, measured from the +y axis *clockwise* (towards +x).
  With this convention eq. 5 inverts eqs. 3-4 exactly.
* Vertex ordering: eq. 5 places R2 on the left and R3 on the right of the median seen
  from R1, i.e. R1 -> R2 -> R3 is counter-clockwise. betaF in (0, pi) loses the ordering,
  so ``inverse(forward(x)) == x`` holds for counter-clockwise ``x``
  (:func:`orientation` > 0); a clockwise triangle comes back mirrored.

All functions are batched over any leading axes. K, K^-1, J^-1 and the degeneracy test are
compiled (:mod:`formation_env.geometry.kernels`, the one implementation, also inlined in the
environment's step kernel); this module validates and loops them over the batch. betaF is computed as
``atan2(|d2 x d3|, d2 . d3)``, which equals eq. 4's arccos but stays accurate near 0 and
pi, where arccos loses precision and its argument can leave [-1, 1] by round-off.

Degenerate formations (coincident or collinear robots, or a desired shape that is not a
triangle) raise :class:`DegenerateFormationError` when ``check=True`` (default), as do bad
shapes and NaN/inf (InputError). ``check=False`` is the internal hot path: no input checks
(the caller passes finite float arrays of shape (..., 6)), finite outputs for degenerate
input (denominators clamped); :func:`degenerate_mask` flags the bad entries.
"""

from __future__ import annotations

import numpy as np

from formation_env.errors import DegenerateFormationError
from formation_env.geometry.constants import MIN_DISTANCE, MIN_SIN_BETA
from formation_env.validation import as_finite_array, check_trailing_shape

__all__ = [
    "MIN_DISTANCE",
    "MIN_SIN_BETA",
    "degenerate_mask",
    "forward",
    "infeasible_shape_mask",
    "inverse",
    "inverse_jacobian",
    "jacobian",
    "orientation",
    "wrap_angle",
]



def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap an angle [rad] into [-pi, pi) (the identity there, as the compiled ``wrap``)."""
    a = np.asarray(angle)
    return np.where((a >= -np.pi) & (a < np.pi), a, (a + np.pi) % (2.0 * np.pi) - np.pi)


def _positions(x: object, validate: bool = True) -> np.ndarray:
    if not validate:  # internal hot paths (check=False): the caller guarantees (..., 6) floats
        return x  # type: ignore[return-value]
    arr = as_finite_array(x, "x (robot positions)")
    check_trailing_shape(arr, (6,), "x (robot positions)")
    return arr


def _pose_shape(q: object, validate: bool = True) -> np.ndarray:
    if not validate:
        return q  # type: ignore[return-value]
    arr = as_finite_array(q, "q (formation pose and shape)")
    check_trailing_shape(arr, (6,), "q (formation pose and shape)")
    return arr


def _sides(x: np.ndarray) -> tuple[np.ndarray, ...]:
    """d2 = h2 - h1, d3 = h3 - h1 and their cross and dot products."""
    d2x, d2y = x[..., 2] - x[..., 0], x[..., 3] - x[..., 1]
    d3x, d3y = x[..., 4] - x[..., 0], x[..., 5] - x[..., 1]
    cross = d2x * d3y - d2y * d3x
    dot = d2x * d3x + d2y * d3y
    return d2x, d2y, d3x, d3y, cross, dot


def orientation(x: object) -> np.ndarray:
    """Sign of the triangle R1 R2 R3: +1 counter-clockwise (the paper's ordering), -1, or 0."""
    *_, cross, _ = _sides(_positions(x))
    return np.sign(cross)


def degenerate_mask(x: object) -> np.ndarray:
    """True where robots are coincident (< MIN_DISTANCE) or collinear (|sin beta| < MIN_SIN_BETA).

    Args:
        x: (..., 6) robot positions [m].
    Returns:
        (...,) bool.
    """
    x = _positions(x)
    return _batched("degenerate_batch", x, (), bool)


def infeasible_shape_mask(q: object) -> np.ndarray:
    """True where a shape [pF, qF, betaF] is not a proper triangle (p, q > 0, 0 < beta < pi)."""
    q = _pose_shape(q)
    p, qq, beta = q[..., 3], q[..., 4], q[..., 5]
    return (
        (p < MIN_DISTANCE)
        | (qq < MIN_DISTANCE)
        | (beta <= 0)
        | (beta >= np.pi)
        | (np.sin(beta) < MIN_SIN_BETA)
    )


def _batched(kernel: str, arr: np.ndarray, trailing: tuple[int, ...], dtype: type = np.float64,
             **flag: bool) -> np.ndarray:
    """Run a compiled per-formation kernel over the leading axes of ``arr`` (..., 6)."""
    from formation_env.geometry import kernels as _geometry_kernel

    flat = np.ascontiguousarray(arr, dtype=np.float64).reshape(-1, 6)
    out = np.empty((flat.shape[0], *trailing), dtype=dtype)
    getattr(_geometry_kernel, kernel)(*flag.values(), flat, out)
    return out.reshape(arr.shape[:-1] + trailing)


def _raise_if(mask: np.ndarray, what: str) -> None:
    if np.any(mask):
        idx = np.argwhere(np.atleast_1d(mask))[0]
        raise DegenerateFormationError(
            f"{what} at batch index {tuple(int(i) for i in idx)} ({int(np.sum(mask))} entries); "
            "pass check=False to get clamped values and use degenerate_mask()"
        )


def forward(x: object, *, check: bool = True) -> np.ndarray:
    """Forward formation kinematics K: robot positions to pose and shape (eqs. 3-4).

    Args:
        x: (..., 6) robot positions [m].
        check: raise DegenerateFormationError for coincident or collinear robots.
    Returns:
        q: (..., 6) = [xF, yF (m), psiF (rad, in [-pi, pi)), pF, qF (m), betaF (rad, [0, pi])].
    """
    x = _positions(x, check)
    if check:
        _raise_if(degenerate_mask(x), "coincident or collinear robots")
    return _batched("map_batch", x, (6,), inverse_map=False)


def jacobian(x: object, *, check: bool = True) -> np.ndarray:
    """Analytic J(x) = dq/dx of :func:`forward` (Section III-A).

    Args:
        x: (..., 6) robot positions [m].
        check: raise DegenerateFormationError where J is singular or undefined.
    Returns:
        (..., 6, 6); row order q = [xF yF psiF pF qF betaF], columns x = [x1 y1 x2 y2 x3 y3].
    """
    x = _positions(x, check)
    if check:
        _raise_if(degenerate_mask(x), "coincident or collinear robots")
    d2x, d2y, d3x, d3y, cross, dot = _sides(x)
    tiny = MIN_DISTANCE**2
    J = np.zeros(x.shape + (6,))
    J[..., 0, 0::2] = 1.0 / 3.0
    J[..., 1, 1::2] = 1.0 / 3.0
    # psiF = atan2(X, Y), X = -(d2x + d3x)/3, Y = -(d2y + d3y)/3.
    X, Y = -(d2x + d3x) / 3.0, -(d2y + d3y) / 3.0
    n2 = np.maximum(X**2 + Y**2, tiny)
    weights = (2.0 / 3.0, -1.0 / 3.0, -1.0 / 3.0)  # dX/dx_i, dY/dy_i
    for i, w in enumerate(weights):
        J[..., 2, 2 * i] = Y * w / n2
        J[..., 2, 2 * i + 1] = -X * w / n2
    p = np.maximum(np.hypot(d2x, d2y), MIN_DISTANCE)
    qq = np.maximum(np.hypot(d3x, d3y), MIN_DISTANCE)
    # pF = |h1 - h2|, qF = |h1 - h3|
    J[..., 3, 0], J[..., 3, 1] = -d2x / p, -d2y / p
    J[..., 3, 2], J[..., 3, 3] = d2x / p, d2y / p
    J[..., 4, 0], J[..., 4, 1] = -d3x / qq, -d3y / qq
    J[..., 4, 4], J[..., 4, 5] = d3x / qq, d3y / qq
    # betaF = atan2(|s|, c): d beta = (c d|s| - |s| dc) / (p^2 q^2)
    sg = np.where(cross >= 0, 1.0, -1.0)
    abs_s = np.abs(cross)
    den = p**2 * qq**2
    db_d2x = (dot * sg * d3y - abs_s * d3x) / den
    db_d2y = (-dot * sg * d3x - abs_s * d3y) / den
    db_d3x = (-dot * sg * d2y - abs_s * d2x) / den
    db_d3y = (dot * sg * d2x - abs_s * d2y) / den
    J[..., 5, 2], J[..., 5, 3] = db_d2x, db_d2y
    J[..., 5, 4], J[..., 5, 5] = db_d3x, db_d3y
    J[..., 5, 0] = -(db_d2x + db_d3x)
    J[..., 5, 1] = -(db_d2y + db_d3y)
    return J


def inverse(q: object, *, check: bool = True) -> np.ndarray:
    """Inverse formation kinematics K^-1 (eq. 5): pose and shape to robot positions.

    Args:
        q: (..., 6) [xF, yF (m), psiF (rad), pF, qF (m), betaF (rad)].
        check: raise DegenerateFormationError unless pF, qF > 0 and 0 < betaF < pi.
    Returns:
        x: (..., 6) robot positions [m], R1 -> R2 -> R3 counter-clockwise.
    """
    q = _pose_shape(q, check)
    if check:
        _raise_if(infeasible_shape_mask(q), "infeasible shape (need pF, qF > 0, 0 < betaF < pi)")
    return _batched("map_batch", q, (6,), inverse_map=True)


def inverse_jacobian(q: object, *, check: bool = True) -> np.ndarray:
    """Analytic J^-1(q) = dx/dq of :func:`inverse` (Section III-A).

    Args:
        q: (..., 6) formation pose and shape.
        check: raise DegenerateFormationError for infeasible shapes.
    Returns:
        (..., 6, 6); rows x = [x1 y1 x2 y2 x3 y3], columns q = [xF yF psiF pF qF betaF].
    """
    q = _pose_shape(q, check)
    if check:
        _raise_if(infeasible_shape_mask(q), "infeasible shape (need pF, qF > 0, 0 < betaF < pi)")
    return _batched("inverse_jacobian_batch", q, (6, 6))
