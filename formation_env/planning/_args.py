"""Argument checks of the planning layer: configuration arrays, times, batch sizes, seeds.

Configuration values raise :class:`~formation_env.errors.ConfigError`; evaluation times
:class:`~formation_env.errors.InputError`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from formation_env.errors import ConfigError, InputError
from formation_env.validation import as_finite_array


def _config_array(value: object, name: str) -> np.ndarray:
    """float64 copy of a configuration array; ConfigError on non-numeric or NaN/inf."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be numeric: {exc}") from None
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ConfigError(f"{name} contains NaN or inf (first at index {bad})")
    return arr


def _check_shape(arr: np.ndarray, shape: tuple[int, ...], name: str) -> None:
    if arr.shape != shape:
        raise ConfigError(f"{name} must have shape {shape}, got {arr.shape}")


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def _times(t: object, n: int) -> np.ndarray:
    """Evaluation times [s] as (n,) float64: a scalar broadcasts, NaN/inf or bad shape raise."""
    arr = as_finite_array(t, "t (time)")
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise InputError(f"t (time) must be a scalar or have shape ({n},), got {arr.shape}")
    return arr


def _positive(value: object, name: str) -> np.ndarray:
    arr = _config_array(value, name)
    if np.any(arr <= 0):
        raise ConfigError(f"{name} must be > 0, got {value!r}")
    return arr


def _range(value: Sequence[float], name: str, lower: float = 0.0,
           upper: float = np.inf, strict: bool = True) -> tuple[float, float]:
    """A (lo, hi) pair with lower < lo <= hi < upper (or <= when not strict)."""
    arr = _config_array(value, name)
    if arr.shape != (2,) or arr[0] > arr[1]:
        raise ConfigError(f"{name} must be a (low, high) pair with low <= high, got {value!r}")
    lo, hi = float(arr[0]), float(arr[1])
    ok = (lo > lower and hi < upper) if strict else (lo >= lower and hi <= upper)
    if not ok:
        raise ConfigError(f"{name} must lie in ({lower}, {upper}), got {value!r}")
    return lo, hi


def _batch_size(n: object) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ConfigError(f"n (number of formations) must be an integer >= 1, got {n!r}")
    return int(n)


def _seeds(seeds: object, n: int | None) -> np.ndarray:
    """(N,) uint64 formation seeds: an array, or a scalar s giving s, s+1, ..., s+n-1."""
    if isinstance(seeds, np.ndarray) and seeds.dtype == np.uint64 and seeds.ndim == 1 and seeds.size \
            and n is None:
        return seeds  # an env's own keys, at every partial reset: nothing to check
    arr = np.asarray(seeds)
    if arr.dtype.kind not in "iu" or arr.ndim > 1:
        raise ConfigError(f"seeds must be a non-negative integer or 1-D integer array, "
                          f"got {seeds!r}")
    if np.any(arr < 0):
        raise ConfigError(f"seeds must be non-negative, got min {int(arr.min())}")
    if arr.ndim == 0:
        count = 1 if n is None else _batch_size(n)
        return arr.astype(np.uint64) + np.arange(count, dtype=np.uint64)
    if arr.size == 0:
        raise ConfigError("seeds must not be empty")
    if n is not None and _batch_size(n) != arr.size:
        raise ConfigError(f"n={n} disagrees with len(seeds)={arr.size}")
    return arr.astype(np.uint64)


def _episodes(episode: object, n: int) -> np.ndarray:
    if isinstance(episode, np.ndarray) and episode.dtype == np.uint64 and episode.shape == (n,):
        return episode
    arr = np.asarray(episode)
    if arr.dtype.kind not in "iu" or np.any(arr < 0) or arr.shape not in ((), (n,)):
        raise ConfigError(f"episode must be a non-negative integer or ({n},) integer array, "
                          f"got {episode!r}")
    return np.broadcast_to(arr.astype(np.uint64), (n,))


def _point(value: Sequence[float], name: str) -> np.ndarray:
    arr = _config_array(value, name)
    if arr.shape != (2,):
        raise ConfigError(f"{name} must be an (x, y) pair [m], got {value!r}")
    return arr
