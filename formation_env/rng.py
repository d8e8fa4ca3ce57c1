"""Counter-based random numbers, so every formation owns its stream whatever the batch size.

A draw is a pure function of (formation seed, episode, step, stream, lane): formation k
of a batch seeded ``s`` gets seed ``s + k`` (the SB3/Gymnasium vector convention), and its
numbers do not depend on how many formations share the batch or on the order in which
they are reset. The hash is splitmix64's finaliser applied to a combination of the
counters; uniforms take the top 53 bits, normals come from Box-Muller. All of it is plain
vectorised numpy on uint64, so a draw for 65,536 formations costs a few array ops.
"""

from __future__ import annotations

import numpy as np

__all__ = ["STREAM_NOISE", "STREAM_OFFSET", "STREAM_RESET", "entropy_seed", "normal", "uniform"]

STREAM_RESET = 1  #: randomisation drawn at reset (theta scaling, offsets, events)
STREAM_NOISE = 2  #: sensor noise drawn every step
STREAM_OFFSET = 3  #: initial pose offsets drawn at reset

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_K_EP = np.uint64(0xD6E8FEB86659FD93)
_K_STEP = np.uint64(0xA0761D6478BD642F)
_K_STREAM = np.uint64(0xE7037ED1A0B428DB)


def _mix(z: np.ndarray) -> np.ndarray:
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def _bits(seeds: np.ndarray, episode: np.ndarray, step: np.ndarray | int, stream: int,
          lanes: int) -> np.ndarray:
    """(N, lanes) uint64 hashes; seeds/episode/step broadcast over N."""
    with np.errstate(over="ignore"):
        base = _mix(np.asarray(seeds, dtype=np.uint64) * _GOLDEN + _GOLDEN)
        base = _mix(base ^ (np.asarray(episode, dtype=np.uint64) * _K_EP))
        base = _mix(base ^ (np.asarray(step, dtype=np.uint64) * _K_STEP)
                    ^ (np.uint64(stream) * _K_STREAM))
        lane = np.arange(1, lanes + 1, dtype=np.uint64) * _GOLDEN
        return _mix(base[..., None] ^ lane)


def uniform(seeds: np.ndarray, episode: np.ndarray, step: np.ndarray | int, stream: int,
            lanes: int) -> np.ndarray:
    """Uniform floats in [0, 1), shape (N, lanes), one independent lane per quantity."""
    return (_bits(seeds, episode, step, stream, lanes) >> np.uint64(11)) * (1.0 / 2.0**53)


def normal(seeds: np.ndarray, episode: np.ndarray, step: np.ndarray | int, stream: int,
           lanes: int) -> np.ndarray:
    """Standard normal floats, shape (N, lanes) (Box-Muller over 2 * lanes uniforms)."""
    u = uniform(seeds, episode, step, stream, 2 * lanes)
    radius = np.sqrt(-2.0 * np.log1p(-u[..., :lanes]))  # 1 - u in (0, 1]: log is finite
    return radius * np.cos(2.0 * np.pi * u[..., lanes:])


def entropy_seed() -> int:
    """A fresh non-negative seed from OS entropy (used when ``seed=None``)."""
    return int(np.random.SeedSequence().generate_state(1, dtype=np.uint32)[0])
