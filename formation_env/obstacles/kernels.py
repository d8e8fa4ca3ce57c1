"""Compiled obstacle geometry: distance, outward normal, ray casts and the K nearest
obstacles of a point, one point per call (the numpy API of :mod:`formation_env.obstacles`
loops them over a batch; an env step can call them inline). Imported lazily (numba).

Obstacles are two arrays: ``circles`` (C, 3) rows [cx, cy, r] and ``segments`` (S, 4)
rows [ax, ay, bx, by] (walls of zero thickness), metres, world frame. Distances are
Euclidean and exact (closed form): a circle's is signed (negative inside), a wall's is
>= 0. The normal is the unit gradient of the distance, pointing from the obstacle to the
point (what a repulsive planner pushes along).
"""

from __future__ import annotations

import math

from formation_env._jit import inline, jit
from formation_env.obstacles.constants import CIRCLE, NO_OBSTACLE, PARALLEL, SEGMENT


@inline
def circle_distance(px, py, cx, cy, r):  # pragma: no cover - compiled
    """(d, nx, ny): signed distance [m] from (px, py) to the circle's boundary (< 0 inside)
    and the outward unit normal. At the centre every direction is a gradient: (1, 0)."""
    dx, dy = px - cx, py - cy
    rho = math.sqrt(dx * dx + dy * dy)
    if rho == 0.0:
        return -r, 1.0, 0.0
    inv = 1.0 / rho
    return rho - r, dx * inv, dy * inv


@inline
def segment_distance(px, py, ax, ay, bx, by):  # pragma: no cover - compiled
    """(d, nx, ny): distance [m] from (px, py) to the segment a-b (>= 0) and the unit normal
    from its closest point to p. On the segment (d = 0): the left normal of a -> b."""
    ex, ey = bx - ax, by - ay
    t = ((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey)
    t = min(max(t, 0.0), 1.0)
    dx, dy = px - (ax + t * ex), py - (ay + t * ey)
    rho = math.sqrt(dx * dx + dy * dy)
    if rho == 0.0:
        inv = 1.0 / math.sqrt(ex * ex + ey * ey)
        return 0.0, -ey * inv, ex * inv
    inv = 1.0 / rho
    return rho, dx * inv, dy * inv


@inline
def nearest_obstacle(px, py, circles, segments):  # pragma: no cover - compiled
    """(d, nx, ny, kind, index) of the obstacle nearest to (px, py): kind CIRCLE or
    SEGMENT and its row; (inf, 0, 0, NO_OBSTACLE, -1) when there is none. Ties: the first."""
    best, bnx, bny, kind, index = math.inf, 0.0, 0.0, NO_OBSTACLE, -1
    for i in range(circles.shape[0]):
        d, nx, ny = circle_distance(px, py, circles[i, 0], circles[i, 1], circles[i, 2])
        if d < best:
            best, bnx, bny, kind, index = d, nx, ny, CIRCLE, i
    for i in range(segments.shape[0]):
        d, nx, ny = segment_distance(px, py, segments[i, 0], segments[i, 1], segments[i, 2], segments[i, 3])
        if d < best:
            best, bnx, bny, kind, index = d, nx, ny, SEGMENT, i
    return best, bnx, bny, kind, index


@inline
def ray_circle(px, py, ux, uy, cx, cy, r):  # pragma: no cover - compiled
    """Distance along the unit ray (ux, uy) from (px, py) to the circle's boundary (0 from
    inside or on it: the sensor is in the obstacle); inf if the ray misses it."""
    dx, dy = px - cx, py - cy
    c = dx * dx + dy * dy - r * r
    if c <= 0.0:
        return 0.0
    b = ux * dx + uy * dy
    disc = b * b - c
    if disc < 0.0 or b >= 0.0:  # misses, or the circle is behind (c > 0 and moving away)
        return math.inf
    return c / (-b + math.sqrt(disc))  # the near root -b - sqrt(disc), without cancellation


@inline
def ray_segment(px, py, ux, uy, ax, ay, bx, by):  # pragma: no cover - compiled
    """Distance along the unit ray (ux, uy) from (px, py) to the segment a-b; inf if the ray
    misses it. A ray along the wall's line hits its nearer end (0 if p is on the wall)."""
    ex, ey = bx - ax, by - ay
    wx, wy = ax - px, ay - py
    length = math.sqrt(ex * ex + ey * ey)
    denom = ux * ey - uy * ex
    if abs(denom) <= PARALLEL * length:
        if abs(wx * uy - wy * ux) > PARALLEL * max(1.0, math.sqrt(wx * wx + wy * wy)):
            return math.inf  # parallel, on another line
        s0 = wx * ux + wy * uy
        s1 = (bx - px) * ux + (by - py) * uy
        if s0 <= 0.0 <= s1 or s1 <= 0.0 <= s0:
            return 0.0
        s = min(s0, s1)
        return s if s > 0.0 else math.inf
    s = (wx * ey - wy * ex) / denom
    u = (wx * uy - wy * ux) / denom
    if s < 0.0 or u < -PARALLEL or u > 1.0 + PARALLEL:  # (a ray through an end point hits it)
        return math.inf
    return s


@inline
def ray_distance(px, py, ux, uy, circles, segments, max_range):  # pragma: no cover - compiled
    """The first obstacle along the unit ray (ux, uy) from (px, py), capped at max_range [m]."""
    best = max_range
    for i in range(circles.shape[0]):
        best = min(best, ray_circle(px, py, ux, uy, circles[i, 0], circles[i, 1], circles[i, 2]))
    for i in range(segments.shape[0]):
        best = min(best, ray_segment(px, py, ux, uy, segments[i, 0], segments[i, 1], segments[i, 2],
                                     segments[i, 3]))
    return best


@jit
def distance_batch(points, circles, segments, d, normal, kind, index):  # pragma: no cover - compiled
    """nearest_obstacle of each row of points (P, 2): d (P,), normal (P, 2), kind, index (P,)."""
    for p in range(points.shape[0]):
        d[p], normal[p, 0], normal[p, 1], kind[p], index[p] = nearest_obstacle(
            points[p, 0], points[p, 1], circles, segments)


@jit
def lidar_batch(poses, angles, max_range, circles, segments, out):  # pragma: no cover - compiled
    """out (P, A): ray_distance from each pose (P, 3) [x, y, psi] along psi + angles[a]."""
    for p in range(poses.shape[0]):
        for a in range(angles.shape[0]):
            phi = poses[p, 2] + angles[a]
            out[p, a] = ray_distance(poses[p, 0], poses[p, 1], math.cos(phi), math.sin(phi), circles,
                                     segments, max_range)


@inline
def nearest_k_into(px, py, psi, circles, segments, rel, dist, mask):  # pragma: no cover - compiled
    """The K = dist.shape[0] obstacles nearest to a robot at (px, py) heading psi, nearest
    first (ties: the earlier row, circles before walls): rel (K, 2) their closest points in
    the robot's frame (x forward, y left), dist (K,) their distances, mask (K,) True where
    a slot holds one (fewer than K obstacles: zeros, False). Insertion into the K slots:
    no allocation (the env step calls it per robot and step)."""
    k_max = dist.shape[0]
    filled = 0
    c, s_ = math.cos(psi), math.sin(psi)
    total = circles.shape[0] + segments.shape[0]
    for i in range(total):
        if i < circles.shape[0]:
            d, nx, ny = circle_distance(px, py, circles[i, 0], circles[i, 1], circles[i, 2])
        else:
            w = segments[i - circles.shape[0]]
            d, nx, ny = segment_distance(px, py, w[0], w[1], w[2], w[3])
        if filled == k_max and d >= dist[k_max - 1]:
            continue
        j = min(filled, k_max - 1)  # the slot it takes, moving farther ones back
        while j > 0 and dist[j - 1] > d:
            dist[j], rel[j, 0], rel[j, 1] = dist[j - 1], rel[j - 1, 0], rel[j - 1, 1]
            j -= 1
        wx, wy = -d * nx, -d * ny  # the closest point p - d n, relative to p
        dist[j], rel[j, 0], rel[j, 1] = d, c * wx + s_ * wy, -s_ * wx + c * wy
        filled = min(filled + 1, k_max)
    for k in range(k_max):
        mask[k] = k < filled
        if k >= filled:
            rel[k, 0], rel[k, 1], dist[k] = 0.0, 0.0, 0.0


@jit
def nearest_k_batch(poses, circles, segments, rel, dist, mask):  # pragma: no cover - compiled
    """:func:`nearest_k_into` for each pose (P, 3): rel (P, K, 2), dist (P, K), mask (P, K)."""
    for p in range(poses.shape[0]):
        nearest_k_into(poses[p, 0], poses[p, 1], poses[p, 2], circles, segments, rel[p], dist[p], mask[p])
