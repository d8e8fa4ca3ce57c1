"""Small input checks shared by every module, so errors name the argument and the problem."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from formation_env.errors import ConfigError, InputError

__all__ = ["as_finite_array", "check_trailing_shape", "require_positive_fields"]


def as_finite_array(value: object, name: str, dtype: type = np.float64) -> np.ndarray:
    """Convert ``value`` to a float array, raising InputError if it holds NaN or inf."""
    try:
        arr = np.array(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {type(value).__name__}: {exc}") from None
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))
        raise InputError(f"{name} contains NaN or inf (first at index {tuple(bad[0])})")
    return arr


def check_trailing_shape(arr: np.ndarray, trailing: Sequence[int], name: str) -> None:
    """Raise InputError unless ``arr.shape`` ends with ``trailing``."""
    trailing = tuple(trailing)
    if arr.shape[arr.ndim - len(trailing):] != trailing or arr.ndim < len(trailing):
        raise InputError(f"{name} must have shape (..., {', '.join(map(str, trailing))}), "
                         f"got {arr.shape}")


def require_positive_fields(obj: object, names: Sequence[str]) -> None:
    """Raise ConfigError naming the first of ``obj``'s fields ``names`` that is not > 0 (NaN too)."""
    for name in names:
        value = getattr(obj, name)
        if not value > 0:
            raise ConfigError(f"{type(obj).__name__}.{name} must be > 0, got {value!r}")
