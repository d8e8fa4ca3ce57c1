"""Summary statistics of the benchmark: mean with a 95 % confidence interval, worst case."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["mean_ci95", "t_critical_975", "wilson_ci95", "worst_fraction_mean"]

# Two-sided 95 % critical values of Student's t for df = 1..30 (standard tables).
_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def t_critical_975(df: int) -> float:
    """t_{0.975, df}; beyond the table a Cornish-Fisher expansion (error < 1e-3 for df > 30)."""
    if df < 1:
        raise ValueError(f"need df >= 1, got {df}")
    if df <= len(_T975):
        return _T975[df - 1]
    z = 1.959964
    return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)


def mean_ci95(values: np.ndarray) -> tuple[float, float]:
    """(mean, half-width of the 95 % t-interval of the mean); half-width 0 for one value or
    identical values."""
    x = np.asarray(values, dtype=np.float64).ravel()
    if x.size == 0:
        raise ValueError("no values")
    if x.size == 1 or (x == x[0]).all():  # identical values (a deterministic scenario): exactly
        return float(x[0]), 0.0  # that value, interval 0 (the float mean and std carry ~1e-17 of noise)
    half = t_critical_975(x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return float(x.mean()), float(half)


def worst_fraction_mean(values: np.ndarray, fraction: float = 0.1) -> float:
    """Mean of the worst (largest) ``fraction`` of the values (at least one value)."""
    x = np.sort(np.asarray(values, dtype=np.float64).ravel())
    k = max(1, int(math.ceil(fraction * x.size)))
    return float(x[-k:].mean())


def wilson_ci95(successes: int, trials: int) -> tuple[float, float]:
    """(low, high) of the Wilson score 95 % interval of a proportion (Wilson 1927): unlike
    p +- 1.96 sqrt(p (1 - p) / n) it stays inside [0, 1] and is not empty at p = 0 or 1,
    which is where a success rate over 20 seeds often is."""
    if trials < 1 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials, trials >= 1; got {successes} of {trials}")
    z = 1.959964
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)
