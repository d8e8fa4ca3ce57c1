"""Counter-based random numbers, so every formation owns its stream whatever the batch size.

A draw is a pure function of (formation seed, episode, step, stream, lane): formation k
of a batch seeded ``s`` gets seed ``s + k`` (the SB3/Gymnasium vector convention), and its
numbers do not depend on how many formations share the batch or on the order in which
they are reset. The hash is splitmix64's finaliser applied to a combination of the
counters; uniforms take the top 53 bits, normals come from Box-Muller. The hash is compiled
(:mod:`formation_env._rng_kernel`): a reset draws a few dozen numbers for a handful of
formations, where numpy's per-call cost dominated.
"""

from __future__ import annotations

import numpy as np

__all__ = ["STREAM_NOISE", "STREAM_OFFSET", "STREAM_RESET", "entropy_seed", "normal", "uniform"]

STREAM_RESET = 1  #: randomisation drawn at reset (theta scaling, offsets, events)
STREAM_NOISE = 2  #: sensor noise drawn every step
STREAM_OFFSET = 3  #: initial pose offsets drawn at reset

def _counters(seeds: np.ndarray, episode: np.ndarray, step: np.ndarray | int) -> tuple[np.ndarray, ...]:
    seeds = np.asarray(seeds, dtype=np.uint64).reshape(-1)
    n = seeds.shape[0]
    return tuple(np.ascontiguousarray(np.broadcast_to(np.asarray(c, dtype=np.uint64), (n,)))
                 for c in (seeds, episode, step))


def uniform(seeds: np.ndarray, episode: np.ndarray, step: np.ndarray | int, stream: int,
            lanes: int) -> np.ndarray:
    """Uniform floats in [0, 1), shape (N, lanes), one independent lane per quantity;
    seeds (N,), episode and step broadcast over N."""
    from formation_env._rng_kernel import uniform_batch

    counters = _counters(seeds, episode, step)
    out = np.empty((counters[0].shape[0], lanes))
    uniform_batch(*counters, np.uint64(stream), out)
    return out


def normal(seeds: np.ndarray, episode: np.ndarray, step: np.ndarray | int, stream: int,
           lanes: int) -> np.ndarray:
    """Standard normal floats, shape (N, lanes) (Box-Muller over 2 * lanes uniforms)."""
    from formation_env._rng_kernel import box_muller

    u = uniform(seeds, episode, step, stream, 2 * lanes)
    out = np.empty((u.shape[0], lanes))
    box_muller(u, out)
    return out


def entropy_seed() -> int:
    """A fresh non-negative seed from OS entropy (used when ``seed=None``)."""
    return int(np.random.SeedSequence().generate_state(1, dtype=np.uint32)[0])
