"""Counter-based random numbers, so every formation owns its stream whatever the batch size.

A draw is a pure function of (formation seed, episode, step, stream, lane): formation k
of a batch seeded ``s`` gets seed ``s + k`` (the SB3/Gymnasium vector convention), and its
numbers do not depend on how many formations share the batch or on the order in which
they are reset. The hash is splitmix64's finaliser applied to a combination of the
counters; uniforms take the top 53 bits, normals come from Box-Muller (:func:`normal`) or
the ziggurat (:func:`ziggurat_normal`, ~6x cheaper). The hash is compiled
(:mod:`formation_env.sim.kernels`): a reset draws a few dozen numbers for a handful of
formations, where numpy's per-call cost dominated.
"""

from __future__ import annotations

import numpy as np

__all__ = ["NOISE_METHODS", "STREAM_NOISE", "STREAM_OFFSET", "STREAM_RESET", "entropy_seed",
           "formation_keys", "normal", "sensor_normal", "seed_key", "uniform", "ziggurat_normal"]

from formation_env.sim.constants import (
    DEFAULT_NOISE_METHOD,
    NOISE_METHODS,
    STREAM_NOISE,
    STREAM_OFFSET,
    STREAM_RESET,
)


def _counters(seeds: np.ndarray, episode: np.ndarray, step: np.ndarray | int) -> tuple[np.ndarray, ...]:
    seeds = np.asarray(seeds, dtype=np.uint64).reshape(-1)
    n = seeds.shape[0]
    return tuple(_counter(c, n) for c in (seeds, episode, step))


def _counter(c: object, n: int) -> np.ndarray:
    """c as a contiguous (n,) uint64 array (the kernels' input): itself if it is one already
    (an env's keys and episode counters at every partial reset), else broadcast."""
    if isinstance(c, np.ndarray) and c.dtype == np.uint64 and c.shape == (n,) and c.flags.c_contiguous:
        return c
    if np.ndim(c) == 0:
        return np.full(n, c, dtype=np.uint64)
    return np.ascontiguousarray(np.broadcast_to(np.asarray(c, dtype=np.uint64), (n,)))


def uniform(seeds: np.ndarray, episode: np.ndarray, step: np.ndarray | int, stream: int,
            lanes: int) -> np.ndarray:
    """Uniform floats in [0, 1), shape (N, lanes), one independent lane per quantity;
    seeds (N,), episode and step broadcast over N."""
    from formation_env.sim.kernels import uniform_batch

    counters = _counters(seeds, episode, step)
    out = np.empty((counters[0].shape[0], lanes))
    uniform_batch(*counters, np.uint64(stream), out)
    return out


def normal(seeds: np.ndarray, episode: np.ndarray, step: np.ndarray | int, stream: int,
           lanes: int) -> np.ndarray:
    """Standard normal floats, shape (N, lanes) (Box-Muller over 2 * lanes uniforms)."""
    from formation_env.sim.kernels import box_muller

    u = uniform(seeds, episode, step, stream, 2 * lanes)
    out = np.empty((u.shape[0], lanes))
    box_muller(u, out)
    return out


def ziggurat_normal(seeds: np.ndarray, episode: np.ndarray, step: np.ndarray | int, stream: int,
                    lanes: int) -> np.ndarray:
    """Standard normal floats, shape (N, lanes), by the ziggurat: lane j's normal is a pure
    function of (seed, episode, step, stream, j), as :func:`normal`'s (other numbers)."""
    from formation_env.sim.kernels import ziggurat_batch

    counters = _counters(seeds, episode, step)
    out = np.empty((counters[0].shape[0], lanes))
    ziggurat_batch(*counters, np.uint64(stream), out)
    return out


def sensor_normal(seeds: np.ndarray, episode: np.ndarray, step: np.ndarray | int, lanes: int,
                  method: str = DEFAULT_NOISE_METHOD) -> np.ndarray:
    """The sensor noise's normals (STREAM_NOISE) by ``method`` (one of :data:`NOISE_METHODS`)."""
    if method not in NOISE_METHODS:
        from formation_env.errors import ConfigError

        raise ConfigError(f"unknown noise method {method!r}; known: {', '.join(NOISE_METHODS)}")
    draw = normal if method == "box-muller" else ziggurat_normal
    return draw(seeds, episode, step, STREAM_NOISE, lanes)


_KEY_SPACE = 1 << 64


def seed_key(seed: object, name: str = "seed") -> int:
    """The 64-bit key of a user seed: any int >= 0 (Python or numpy, as Gymnasium accepts).

    Seeds below 2**64 are their own key (so every seed that worked before keeps its
    numbers); larger ones are folded by SHA-256 of their decimal digits, so 2**64 and 0
    are different streams. Raises InputError for negative, non-integral or bool-free junk.
    """
    import hashlib
    import numbers

    from formation_env.errors import InputError

    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise InputError(f"{name} must be an int >= 0, got {type(seed).__name__} {seed!r}")
    seed = int(seed)
    if seed < _KEY_SPACE:
        return seed
    return int.from_bytes(hashlib.sha256(str(seed).encode()).digest()[:8], "little")


def formation_keys(seed: object, indices: np.ndarray) -> np.ndarray:
    """(len(indices),) uint64 keys of formations ``indices`` of a batch seeded ``seed``:
    seed_key(seed) + k modulo 2**64 (formation k of the batch gets seed + k)."""
    idx = np.asarray(indices, dtype=np.uint64)
    return np.uint64(seed_key(seed)) + idx  # array arithmetic wraps modulo 2**64


def entropy_seed() -> int:
    """A fresh non-negative seed from OS entropy (used when ``seed=None``)."""
    return int(np.random.SeedSequence().generate_state(1, dtype=np.uint32)[0])
