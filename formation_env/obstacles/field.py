"""Obstacles as data: circles and wall segments, with the queries an on-line planning layer
and an observation need (distance, clearance, lidar, the K nearest), batched over points.

One implementation: each query loops the compiled per-point kernels of
:mod:`formation_env.obstacles.kernels` over the batch. Metres and radians, world frame;
a robot's frame has x along its heading psi.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from formation_env.errors import ConfigError, InputError
from formation_env.obstacles.constants import MIN_LENGTH, MIN_RADIUS
from formation_env.validation import as_finite_array, check_trailing_shape, config_int, config_real

__all__ = ["Obstacles"]


def _rows(value: object, width: int, name: str) -> np.ndarray:
    """``value`` as a read-only (M, width) float64 array (M may be 0), or ConfigError."""
    try:
        arr = as_finite_array(value, name)
    except InputError as exc:
        raise ConfigError(str(exc)) from None
    if arr.size == 0:
        arr = arr.reshape(0, width)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ConfigError(f"{name} must have shape (M, {width}), got {arr.shape}")
    arr = np.ascontiguousarray(arr)
    arr.flags.writeable = False
    return arr


class Obstacles:
    """A static set of obstacles: ``circles`` (C, 3) rows [cx, cy, r] and ``segments`` (S, 4)
    rows [ax, ay, bx, by] (walls of zero thickness), metres, world frame.

    Refused (ConfigError, nothing built): NaN/inf, a wrong shape, a radius below
    MIN_RADIUS, a wall shorter than MIN_LENGTH. The arrays are read-only (an Obstacles
    may be shared by many formations and scenarios).
    """

    __slots__ = ("circles", "segments")

    def __init__(self, circles: object = (), segments: object = ()) -> None:
        c = _rows(circles, 3, "circles")
        s = _rows(segments, 4, "segments")
        small = np.flatnonzero(c[:, 2] < MIN_RADIUS)
        if small.size:
            raise ConfigError(f"circles: radius must be >= {MIN_RADIUS} m, got {float(c[small[0], 2])!r} "
                              f"(row {small[0]})")
        length = np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1])
        short = np.flatnonzero(length < MIN_LENGTH)
        if short.size:
            raise ConfigError(f"segments: a wall must be >= {MIN_LENGTH} m long, row {short[0]} is "
                              f"{float(length[short[0]])!r} m")
        self.circles, self.segments = c, s

    @property
    def num_obstacles(self) -> int:
        return self.circles.shape[0] + self.segments.shape[0]

    def __len__(self) -> int:
        return self.num_obstacles

    def __repr__(self) -> str:
        return f"Obstacles({self.circles.shape[0]} circles, {self.segments.shape[0]} segments)"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Obstacles):
            return NotImplemented
        return bool(np.array_equal(self.circles, other.circles)
                    and np.array_equal(self.segments, other.segments))

    # ------------------------------------------------------------------ data
    def to_dict(self) -> dict[str, list[list[float]]]:
        """JSON-ready {"circles": [[cx, cy, r], ...], "segments": [[ax, ay, bx, by], ...]}."""
        return {"circles": self.circles.tolist(), "segments": self.segments.tolist()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Obstacles:
        """The inverse of :meth:`to_dict`; unknown keys are refused (a typo is not silent)."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"obstacles must be a mapping with 'circles' and/or 'segments', "
                              f"got {type(data).__name__}")
        unknown = sorted(set(data) - {"circles", "segments"})
        if unknown:
            raise ConfigError(f"obstacles: unknown key(s) {unknown}; known: ['circles', 'segments']")
        return cls(data.get("circles", ()), data.get("segments", ()))

    def translated(self, offset: object) -> Obstacles:
        """The same obstacles moved by ``offset`` [dx, dy] (m)."""
        d = as_finite_array(offset, "offset")
        if d.shape != (2,):
            raise InputError(f"offset must have shape (2,), got {d.shape}")
        return Obstacles(self.circles + np.r_[d, 0.0], self.segments + np.tile(d, 2))

    def rotated(self, angle: float, center: object = (0.0, 0.0)) -> Obstacles:
        """The same obstacles rotated by ``angle`` [rad] (counter-clockwise) about ``center``."""
        a = config_real(angle, "angle")
        c0 = as_finite_array(center, "center")
        if c0.shape != (2,):
            raise InputError(f"center must have shape (2,), got {c0.shape}")
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])

        def move(p: np.ndarray) -> np.ndarray:
            return (p - c0) @ rot.T + c0

        circles = np.c_[move(self.circles[:, :2]), self.circles[:, 2]]
        segments = np.c_[move(self.segments[:, :2]), move(self.segments[:, 2:])]
        return Obstacles(circles, segments)

    # ------------------------------------------------------------------ queries
    @staticmethod
    def _points(points: object, width: int, name: str) -> tuple[np.ndarray, tuple[int, ...]]:
        arr = as_finite_array(points, name)
        check_trailing_shape(arr, (width,), name)
        return np.ascontiguousarray(arr.reshape(-1, width)), arr.shape[:-1]

    def nearest(self, points: object) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The obstacle nearest to each point (..., 2): distance (...) [m] (a circle's is
        negative inside it; inf with no obstacle), unit normal (..., 2) from the obstacle to
        the point, kind (...) (constants CIRCLE, SEGMENT, NO_OBSTACLE) and row index (...)."""
        from formation_env.obstacles.kernels import distance_batch

        pts, lead = self._points(points, 2, "points")
        d, normal = np.empty(len(pts)), np.empty((len(pts), 2))
        kind, index = np.empty(len(pts), np.int64), np.empty(len(pts), np.int64)
        distance_batch(pts, self.circles, self.segments, d, normal, kind, index)
        return d.reshape(lead), normal.reshape(*lead, 2), kind.reshape(lead), index.reshape(lead)

    def distance(self, points: object) -> np.ndarray:
        """Distance [m] from each point (..., 2) to the nearest obstacle (< 0 inside a circle)."""
        return self.nearest(points)[0]

    def clearance(self, points: object, radius: float = 0.0) -> np.ndarray:
        """Gap [m] between discs of ``radius`` (a robot's footprint) at points (..., 2) and the
        nearest obstacle: distance - radius; <= 0 is a collision."""
        r = config_real(radius, "radius", low=0.0)
        return self.distance(points) - r

    def lidar(self, poses: object, num_rays: int, max_range: float, fov: float = 2 * np.pi) -> np.ndarray:
        """Range readings (..., num_rays) [m] from poses (..., 3) [x, y, psi]: rays at
        psi + angles evenly spread over ``fov`` (centred on the heading; a full circle
        starts at the heading and leaves out the duplicate 2 pi), capped at ``max_range``."""
        from formation_env.obstacles.kernels import lidar_batch

        n = config_int(num_rays, "num_rays", low=1)
        cap = config_real(max_range, "max_range", low=0.0, strict=True)
        width = config_real(fov, "fov", low=0.0, strict=True)
        if width > 2 * np.pi:
            raise ConfigError(f"fov must be <= 2 pi, got {width!r}")
        angles = self.ray_angles(n, width)
        pts, lead = self._points(poses, 3, "poses")
        out = np.empty((len(pts), n))
        lidar_batch(pts, angles, cap, self.circles, self.segments, out)
        return out.reshape(*lead, n)

    @staticmethod
    def ray_angles(num_rays: int, fov: float) -> np.ndarray:
        """The rays' angles [rad] relative to the heading, as :meth:`lidar` casts them."""
        if fov >= 2 * np.pi:
            return np.arange(num_rays) * (2 * np.pi / num_rays)
        return np.linspace(-fov / 2, fov / 2, num_rays) if num_rays > 1 else np.zeros(1)

    def nearest_k(self, poses: object, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The k nearest obstacles of each pose (..., 3) [x, y, psi], nearest first: each
        one's closest point in the robot's frame (..., k, 2) (x forward, y left), its
        distance (..., k) [m], and a mask (..., k) (False: padding, fewer than k obstacles;
        its position and distance are 0)."""
        from formation_env.obstacles.kernels import nearest_k_batch

        slots = config_int(k, "k", low=1)
        pts, lead = self._points(poses, 3, "poses")
        rel, dist = np.empty((len(pts), slots, 2)), np.empty((len(pts), slots))
        mask = np.empty((len(pts), slots), dtype=bool)
        nearest_k_batch(pts, self.circles, self.segments, rel, dist, mask)
        return rel.reshape(*lead, slots, 2), dist.reshape(*lead, slots), mask.reshape(*lead, slots)
