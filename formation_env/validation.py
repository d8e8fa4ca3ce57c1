"""Small input checks shared by every module, so errors name the argument and the problem."""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

import numpy as np

from formation_env.errors import ConfigError, InputError

__all__ = ["action_array", "as_finite_array", "check_trailing_shape", "config_int", "config_real",
           "require_positive_fields"]


def as_finite_array(value: object, name: str, dtype: type = np.float64) -> np.ndarray:
    """Convert ``value`` to a float array, raising InputError if it holds NaN or inf (or
    complex numbers, whose imaginary part the conversion would drop with only a warning)."""
    try:  # (iscomplexobj converts a list: a ragged one is a ValueError there already)
        complex_values = np.iscomplexobj(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {type(value).__name__}: {exc}") from None
    if complex_values:
        raise InputError(f"{name} must be real, got complex values")
    try:
        arr = np.array(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {type(value).__name__}: {exc}") from None
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))
        raise InputError(f"{name} contains NaN or inf (first at index {tuple(int(i) for i in bad[0])})")
    return arr


def action_array(value: object, shape: tuple[int, ...], name: str, what: str = "") -> np.ndarray:
    """``value`` as a float64 array of ``shape``, or InputError naming ``name``: not numeric,
    complex (the cast would drop the imaginary part with only a warning), or another shape
    (``what`` says what the axes are). Finiteness is the caller's check (one per step)."""
    try:
        if np.iscomplexobj(value):
            raise TypeError("complex")
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a real numeric array of shape {shape}, "
                         f"got {type(value).__name__}") from None
    if arr.shape != shape:
        raise InputError(f"{name} must have shape {shape}{' ' + what if what else ''}, got {arr.shape}")
    return arr


def check_trailing_shape(arr: np.ndarray, trailing: Sequence[int], name: str) -> None:
    """Raise InputError unless ``arr.shape`` ends with ``trailing``."""
    trailing = tuple(trailing)
    if arr.shape[arr.ndim - len(trailing):] != trailing or arr.ndim < len(trailing):
        raise InputError(f"{name} must have shape (..., {', '.join(map(str, trailing))}), "
                         f"got {arr.shape}")


def config_real(value: object, name: str, *, low: float | None = None, strict: bool = False,
                allow_inf: bool = False) -> float:
    """``value`` as a float, or ConfigError naming ``name``: a real number (not a bool or a
    string), not NaN, finite unless ``allow_inf`` (then +inf only), and >= ``low`` (> with
    ``strict``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    x = float(value)
    if math.isnan(x) or (math.isinf(x) and not (allow_inf and x > 0)):
        raise ConfigError(f"{name} must be {'a number' if allow_inf else 'finite'}, got {value!r}")
    if low is not None and (x <= low if strict else x < low):
        raise ConfigError(f"{name} must be {'>' if strict else '>='} {low:g}, got {value!r}")
    return x


def config_int(value: object, name: str, *, low: int = 1) -> int:
    """``value`` as an int >= ``low``, or ConfigError: ints, numpy ints and integral floats
    (600.0) pass; 2.7, True, "3" and NaN do not (no silent truncation)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} must be an int, got {type(value).__name__} {value!r}")
    if isinstance(value, numbers.Integral):
        out = int(value)
    elif math.isfinite(value) and float(value).is_integer():
        out = int(value)
    else:
        raise ConfigError(f"{name} must be an int, got {value!r}")
    if out < low:
        raise ConfigError(f"{name} must be >= {low}, got {value!r}")
    return out


def require_positive_fields(obj: object, names: Sequence[str]) -> None:
    """Raise ConfigError naming the first of ``obj``'s fields ``names`` that is not > 0
    (NaN, strings and bools too); +inf passes (a limit switched off)."""
    for name in names:
        config_real(getattr(obj, name), f"{type(obj).__name__}.{name}", low=0.0, strict=True,
                    allow_inf=True)
