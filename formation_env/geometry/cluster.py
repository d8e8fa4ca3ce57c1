"""A formation of R >= 3 robots: a leading triangle (the paper's, eqs. 3-5) and the other
robots placed in its frame (issue 15, geometry only; the environment still uses the triangle).

Definition
----------
* ``x = [x1 y1 x2 y2 ... xR yR]``: the robots' points of interest [m], shape (..., 2R).
* ``q = [xF yF psiF pF qF betaF  d_4 ... d_R]``, shape (..., 2R):

  - the first six are exactly :func:`formation_env.geometry.triangle.forward` of robots 1-3
    (eqs. 3-4): centroid c = (xF, yF) [m] of robots 1-3, heading psiF [rad] measured from
    +y *clockwise* (the direction from c to R1), pF = |R1R2|, qF = |R1R3| [m], betaF [rad];
  - ``d_k = [lateral_k, longitudinal_k]`` [m] for k = 4..R: robot k's position relative to c,
    in the formation frame of the leading triangle. Its longitudinal axis is the heading
    h = (sin psiF, cos psiF) (from c towards R1), its lateral axis e_right = (cos psiF,
    -sin psiF) points to the RIGHT of h (h turned 90 deg clockwise)::

        d_k = (e_right . (x_k - c), h . (x_k - c)) = Rot(psiF)^T (x_k - c),
        x_k = c + lateral_k e_right + longitudinal_k h = c + Rot(psiF) d_k,
        Rot(psiF) = [[cos psiF, sin psiF], [-sin psiF, cos psiF]]   (columns e_right, h).

    At psiF = 0 the frame is the world's (h = +y, e_right = +x) and d_k = x_k - c. This
    matches triangle.py's picture: seen from R1 looking along h, R2 has a negative lateral
    coordinate (left) and R3 a positive one (right), R1 -> R2 -> R3 counter-clockwise.

For R = 3 every function here returns what triangle.py's does (they are called, not
re-derived: eqs. 3-5 have one implementation). As there, ``inverse_n(forward_n(x)) == x``
holds when the leading triangle is counter-clockwise (``orientation(x[..., :6]) > 0``); a
clockwise one comes back mirrored (R2, R3 and the followers all mirrored consistently).

Why this definition (and not cluster-space coordinates of all R robots, or a chain of
triangles, each robot's place given by a triangle on two earlier ones)?

* R = 3 is the paper's formation, unchanged, so everything built on it carries over.
* J = dq/dx and J^-1 = dx/dq stay analytic and block lower-triangular::

      J    = [[J3,            0                 ],    J^-1 = [[J3^-1,         0               ],
              [d(d)/d(x1..3), blockdiag(Rot^T)  ]]            [dx_k/d(xF,yF,psiF), blockdiag(Rot)]]

  (a chain of triangles couples each robot to the ones before it through nested eq. 5s).
* The only singularity is the paper's, a degenerate leading triangle: the follower blocks
  are rotations (det 1), so ``det J = det J3`` and J^-1 exists wherever J3^-1 does. (Cluster
  space of all R robots has more singular configurations, and its shape variables lose a
  direct geometric meaning beyond three robots.)
* Each follower's coordinates mean something direct: where it stands in the formation
  frame (e.g. d_k = (0, -2) is "2 m straight behind the leading triangle's centroid").

The cost: the formation's pose (centroid and heading) is that of robots 1-3, not of the
whole group; moving a follower does not move the pose. A user who wants the pose to be the
centroid and heading of all R robots should choose cluster-space coordinates instead.
Followers may coincide with each other or with robots 1-3 without any mathematical
singularity (collision avoidance is not the geometry's business).

Shape families (:func:`regular_polygon`, :func:`line_abreast`, :func:`wedge`,
:func:`column`) return the shape part ``q[3:] = [pF, qF, betaF, d_4, ..., d_R]`` for R
robots; prepend a pose ``[xF, yF, psiF]`` to get q. They lay out the robots in the
formation frame with R1 ahead on the axis and R2, R3 placed symmetrically about the axis
(left, right), so the leading triangle's centroid lies on the axis and its heading is the
family's forward direction. Each keeps the leading triangle non-degenerate (see each); a
bad parameter (R < 3, a length <= 0, an angle out of range) raises ConfigError naming it.

Validation as in triangle.py: bad shapes (an odd last axis, or fewer than 3 robots) and
NaN/inf raise InputError naming the argument; a degenerate leading triangle raises
DegenerateFormationError when ``check=True`` (``check=False``: no finiteness or degeneracy
checks, clamped finite values; ``degenerate_mask(x[..., :6])`` flags the bad entries).
"""

from __future__ import annotations

import math

import numpy as np

from formation_env.errors import ConfigError, InputError
from formation_env.geometry import triangle
from formation_env.validation import as_finite_array, config_int, config_real

__all__ = [
    "column",
    "forward_n",
    "hull_order",
    "inverse_jacobian_n",
    "inverse_n",
    "jacobian_n",
    "line_abreast",
    "num_robots",
    "regular_polygon",
    "wedge",
]

_X_NAME = "x (robot positions)"
_Q_NAME = "q (formation pose, shape and follower offsets)"


def _as_state(value: object, name: str, finite: bool = True) -> tuple[np.ndarray, int]:
    """``value`` as a float array of shape (..., 2R) with R >= 3, and R; InputError otherwise."""
    try:
        if finite:
            arr = as_finite_array(value, name)
        else:
            if np.iscomplexobj(value):
                raise TypeError("complex")
            arr = np.asarray(value, dtype=np.float64)
    except InputError:
        raise
    except (TypeError, ValueError):  # also a ragged list, which np.iscomplexobj itself refuses
        raise InputError(f"{name} must be a real numeric array, got {type(value).__name__}") from None
    n = arr.shape[-1] if arr.ndim else None
    if n is None or n % 2 or n < 6:
        raise InputError(f"{name} must have shape (..., 2R) with R >= 3 robots (an even length >= 6), "
                         f"got {arr.shape}")
    return arr, n // 2


def num_robots(x_or_q: object) -> int:
    """The robot count R of robot positions x or formation coordinates q, shape (..., 2R).

    Raises InputError unless the last axis is even and >= 6 (R >= 3: the leading triangle).
    """
    return _as_state(x_or_q, "x_or_q (robot positions or formation coordinates)", finite=False)[1]


def _cos_sin(psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.cos(psi), np.sin(psi)


def forward_n(x: object, *, check: bool = True) -> np.ndarray:
    """Forward kinematics of an R-robot formation: robot positions to q (eqs. 3-4 + frame).

    Args:
        x: (..., 2R) robot positions [m], R >= 3.
        check: raise DegenerateFormationError if robots 1-3 are coincident or collinear.
    Returns:
        q: (..., 2R) = [xF, yF (m), psiF (rad, in [-pi, pi)), pF, qF (m), betaF (rad),
        then d_k = (lateral, longitudinal) (m) of robots k = 4..R in the formation frame].
    """
    x, R = _as_state(x, _X_NAME, finite=check)
    q3 = triangle.forward(x[..., :6], check=check)  # eqs. 3-4
    if R == 3:
        return q3
    rel = x[..., 6:].reshape(x.shape[:-1] + (R - 3, 2)) - q3[..., None, 0:2]
    c, s = _cos_sin(q3[..., 2:3])
    lat = c * rel[..., 0] - s * rel[..., 1]  # e_right . (x_k - c)
    lon = s * rel[..., 0] + c * rel[..., 1]  # h . (x_k - c)
    d = np.stack([lat, lon], -1).reshape(x.shape[:-1] + (2 * R - 6,))
    return np.concatenate([q3, d], -1)


def inverse_n(q: object, *, check: bool = True) -> np.ndarray:
    """Inverse kinematics of an R-robot formation: q to robot positions (eq. 5 + frame).

    Args:
        q: (..., 2R) = [xF, yF (m), psiF (rad), pF, qF (m), betaF (rad), d_4, ..., d_R (m)].
        check: raise DegenerateFormationError unless pF, qF > 0 and 0 < betaF < pi.
    Returns:
        x: (..., 2R) robot positions [m]; R1 -> R2 -> R3 counter-clockwise,
        x_k = c + lateral_k e_right + longitudinal_k h for k >= 4.
    """
    q, R = _as_state(q, _Q_NAME, finite=check)
    x3 = triangle.inverse(q[..., :6], check=check)  # eq. 5
    if R == 3:
        return x3
    d = q[..., 6:].reshape(q.shape[:-1] + (R - 3, 2))
    c, s = _cos_sin(q[..., 2:3])
    lat, lon = d[..., 0], d[..., 1]
    xk = q[..., None, 0] + lat * c + lon * s
    yk = q[..., None, 1] - lat * s + lon * c
    return np.concatenate([x3, np.stack([xk, yk], -1).reshape(q.shape[:-1] + (2 * R - 6,))], -1)


def jacobian_n(x: object, *, check: bool = True) -> np.ndarray:
    """Analytic J(x) = dq/dx of :func:`forward_n`, block lower-triangular.

    Rows 0-5 are triangle.jacobian (J3, Section III-A) on columns 0-5. Follower k's rows:
    d(d_k)/d(x_k) = Rot(psiF)^T, and for each of robots j = 1..3,
    d(d_k)/d(x_j) = -Rot^T / 3 + (-longitudinal_k, lateral_k) (x) d(psiF)/d(x_j)
    (the centroid moves by a third of x_j; turning the frame by psiF turns d_k the other way).

    Args:
        x: (..., 2R) robot positions [m].
        check: raise DegenerateFormationError where J is singular or undefined.
    Returns:
        (..., 2R, 2R); rows ordered as q, columns as x. det J = det J3.
    """
    x, R = _as_state(x, _X_NAME, finite=check)
    J3 = triangle.jacobian(x[..., :6], check=check)
    if R == 3:
        return J3
    lead, F = x.shape[:-1], R - 3
    q = forward_n(x, check=False)
    c, s = np.cos(q[..., 2]), np.sin(q[..., 2])
    d = q[..., 6:].reshape(lead + (F, 2))
    rot_t = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (..., 2, 2)
    dd_dpsi = np.stack([-d[..., 1], d[..., 0]], -1)  # (..., F, 2)
    J = np.zeros(lead + (2 * R, 2 * R))
    J[..., :6, :6] = J3
    for j in range(3):
        dpsi_dxj = J3[..., None, None, 2, 2 * j:2 * j + 2]  # (..., 1, 1, 2)
        block = -rot_t[..., None, :, :] / 3.0 + dd_dpsi[..., :, :, None] * dpsi_dxj
        J[..., 6:, 2 * j:2 * j + 2] = block.reshape(lead + (2 * F, 2))
    for f in range(F):
        r = 6 + 2 * f
        J[..., r:r + 2, r:r + 2] = rot_t
    return J


def inverse_jacobian_n(q: object, *, check: bool = True) -> np.ndarray:
    """Analytic J^-1(q) = dx/dq of :func:`inverse_n`, block lower-triangular.

    Rows 0-5 are triangle.inverse_jacobian (J3^-1, Section III-A) on columns 0-5. Follower
    k's rows: dx_k/d(xF, yF) = I, dx_k/d(psiF) = dRot/dpsiF d_k = (-lat sin + lon cos,
    -lat cos - lon sin), dx_k/d(pF, qF, betaF) = 0, dx_k/d(d_k) = Rot(psiF).

    Args:
        q: (..., 2R) formation coordinates (see :func:`inverse_n`).
        check: raise DegenerateFormationError for an infeasible leading shape.
    Returns:
        (..., 2R, 2R); rows ordered as x, columns as q.
    """
    q, R = _as_state(q, _Q_NAME, finite=check)
    Ji3 = triangle.inverse_jacobian(q[..., :6], check=check)
    if R == 3:
        return Ji3
    lead, F = q.shape[:-1], R - 3
    c, s = np.cos(q[..., 2]), np.sin(q[..., 2])
    lat, lon = q[..., 6::2], q[..., 7::2]  # (..., F)
    rot = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)  # (..., 2, 2)
    Ji = np.zeros(lead + (2 * R, 2 * R))
    Ji[..., :6, :6] = Ji3
    Ji[..., 6::2, 0] = 1.0
    Ji[..., 7::2, 1] = 1.0
    Ji[..., 6::2, 2] = -lat * s[..., None] + lon * c[..., None]
    Ji[..., 7::2, 2] = -lat * c[..., None] - lon * s[..., None]
    for f in range(F):
        r = 6 + 2 * f
        Ji[..., r:r + 2, r:r + 2] = rot
    return Ji


# ------------------------------------------------------------------------------ shape families
def _shape_from_points(points: np.ndarray) -> np.ndarray:
    """q[3:] of robots laid out at ``points`` (R, 2) [m] (lateral, longitudinal): computed by
    :func:`forward_n` (one implementation), which refuses a degenerate leading triangle."""
    return forward_n(points.reshape(-1), check=True)[3:]


def _count(R: object) -> int:
    return config_int(R, "R (number of robots)", low=3)


def _length(value: object, name: str) -> float:
    return config_real(value, name, low=0.0, strict=True)


def regular_polygon(R: int, radius: float, *, spread: bool = False) -> np.ndarray:
    """Shape part q[3:] of R robots at the vertices of a regular R-gon.

    R1 is the front vertex (on the axis, ``radius`` [m] ahead of the polygon's centre), R2
    its left and R3 its right neighbour, so the leading triangle is isosceles about the axis
    with pF = qF = 2 radius sin(pi / R) and betaF = pi (R - 2) / R (the inscribed angle);
    robots 4..R continue counter-clockwise from R2 round to R3's other neighbour.
    R = 3: the equilateral triangle, pF = qF = sqrt(3) radius, betaF = pi / 3.

    ``spread=True``: R2 and R3 are the vertices a third of the way round instead (k =
    round(R / 3) to the left, R - k to the right; the others counter-clockwise from R1), a
    near-equilateral leading triangle around the polygon's centre. The neighbours' triangle
    gets flat as R grows (its centroid 2/3 radius (1 - cos(2 pi / R)) behind R1: 0.17 m at
    R = 12 with 1 m sides), so a few cm of position noise turn its heading, and with it every
    follower's d_k, by tens of degrees; the spread one's centroid is near the centre, and
    its heading is as well defined as the paper's triangle's. Same as the default for R = 3.

    Args:
        R: number of robots (>= 3).
        radius: circumradius [m] (> 0).
        spread: R2, R3 a third of the way round (True) or R1's neighbours (False).
    Returns:
        (2R - 3,) = [pF, qF (m), betaF (rad), d_4, ..., d_R (m)].
    """
    R, radius = _count(R), _length(radius, "radius")
    if spread:
        left = max(1, round(R / 3))
        k = np.array([0, left, R - left] + [j for j in range(1, R) if j not in (left, R - left)])
    else:
        k = np.array([0, 1, R - 1] + list(range(2, R - 1)))  # vertex index counter-clockwise from the front
    ang = 2.0 * np.pi * k / R
    return _shape_from_points(radius * np.stack([-np.sin(ang), np.cos(ang)], -1))


def line_abreast(R: int, spacing: float, *, offset: float | None = None) -> np.ndarray:
    """Shape part q[3:] of R robots side by side (a line across the heading), ``spacing`` apart.

    Three collinear robots are the paper's singularity (betaF = pi), so the line is bent:
    R1 stands in the middle, ``offset`` [m] ahead of the others; R2 is ``spacing`` to its
    left, R3 ``spacing`` to its right (betaF = 2 atan(spacing / offset), short of pi), and
    robots 4, 5, 6, ... extend the line alternately left and right (R4 left of R2, R5 right
    of R3, ...; an even R has one more robot on the left). All but R1 are exactly collinear.

    Args:
        R: number of robots (>= 3).
        spacing: lateral distance between neighbours [m] (> 0).
        offset: how far R1 stands ahead of the line [m] (> 0); default spacing / 10
            (betaF = 2 atan(10) = 2.94 rad, sin betaF = 0.20).
    Returns:
        (2R - 3,) = [pF, qF, betaF, d_4, ..., d_R].
    """
    R, spacing = _count(R), _length(spacing, "spacing")
    offset = spacing / 10.0 if offset is None else _length(offset, "offset")
    pts = [(0.0, offset), (-spacing, 0.0), (spacing, 0.0)]
    for k in range(4, R + 1):  # k = 4: left, 5: right, ...
        j = (k - 2) // 2 + 1  # places from R1
        pts.append((-j * spacing if k % 2 == 0 else j * spacing, 0.0))
    return _shape_from_points(np.array(pts))


def wedge(R: int, spacing: float, angle: float) -> np.ndarray:
    """Shape part q[3:] of R robots in a V (wedge) with R1 at the apex.

    Each arm trails back from R1 at ``angle`` from the line straight behind it (half the V's
    opening, so betaF = 2 angle); the left arm holds R2, R4, R6, ..., the right arm R3, R5,
    R7, ..., the n-th robot of an arm ``n spacing`` from R1 along it.

    Args:
        R: number of robots (>= 3).
        spacing: distance between neighbours along an arm [m] (> 0).
        angle: half-opening [rad], 0 < angle < pi/2 (0 is a column, pi/2 a line: both
            collinear leading triangles; DegenerateFormationError within MIN_SIN_BETA of them).
    Returns:
        (2R - 3,) = [pF, qF, betaF, d_4, ..., d_R].
    """
    R, spacing, angle = _count(R), _length(spacing, "spacing"), _length(angle, "angle")
    if not angle < math.pi / 2:
        raise ConfigError(f"angle must be in (0, pi/2) rad, got {angle!r}")
    pts = [(0.0, 0.0)]
    for k in range(2, R + 1):
        n = k // 2  # R2, R3: 1; R4, R5: 2; ...
        side = -1.0 if k % 2 == 0 else 1.0  # even: left arm
        pts.append((side * n * spacing * math.sin(angle), -n * spacing * math.cos(angle)))
    return _shape_from_points(np.array(pts))


def column(R: int, spacing: float, *, offset: float | None = None) -> np.ndarray:
    """Shape part q[3:] of R robots in a column (one behind the other) behind R1.

    Three collinear robots are the paper's singularity (betaF = 0), so the head of the
    column zigzags: R2 is ``spacing`` behind R1 and ``offset`` [m] to the left, R3
    ``2 spacing`` behind and ``offset`` to the right (the leading centroid stays on the axis,
    betaF = atan(offset / spacing) + atan(offset / (2 spacing)) > 0); robots k = 4..R are
    exactly on the axis, ``(k - 1) spacing`` behind R1.

    Args:
        R: number of robots (>= 3).
        spacing: longitudinal distance between neighbours [m] (> 0).
        offset: lateral displacement of R2 and R3 [m] (> 0); default spacing / 10
            (betaF = 0.149 rad).
    Returns:
        (2R - 3,) = [pF, qF, betaF, d_4, ..., d_R].
    """
    R, spacing = _count(R), _length(spacing, "spacing")
    offset = spacing / 10.0 if offset is None else _length(offset, "offset")
    pts = [(0.0, 0.0), (-offset, -spacing), (offset, -2.0 * spacing)]
    pts += [(0.0, -(k - 1) * spacing) for k in range(4, R + 1)]
    return _shape_from_points(np.array(pts))


def hull_order(points: np.ndarray) -> np.ndarray:
    """Indices of the convex hull of (M, 2) points [m], counter-clockwise (Andrew's monotone
    chain): the outline drawn for an R-robot formation (Fig. 3 panels, the env's render)."""
    idx = sorted(range(len(points)), key=lambda i: (points[i, 0], points[i, 1]))

    def cross(o: int, a: int, b: int) -> float:
        (ox, oy), (ax_, ay), (bx, by) = points[o], points[a], points[b]
        return (ax_ - ox) * (by - oy) - (ay - oy) * (bx - ox)

    chain: list[int] = []
    for part in (idx, idx[::-1]):  # lower, then upper hull
        start = len(chain)
        for i in part:
            while len(chain) >= start + 2 and cross(chain[-2], chain[-1], i) <= 0:
                chain.pop()
            chain.append(i)
        chain.pop()  # each part's last point starts the other
    return np.array(chain)
