"""Compiled counter-based hash of :mod:`formation_env.rng` (its only implementation; see
there). Every operand is uint64 (numba, like numpy, would turn uint64 op int64 into a
float); the arithmetic wraps, as splitmix64 wants. Imported lazily (numba)."""

from __future__ import annotations

import math

import numpy as np

from formation_env._jit import inline, jit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_K_EP = np.uint64(0xD6E8FEB86659FD93)
_K_STEP = np.uint64(0xA0761D6478BD642F)
_K_STREAM = np.uint64(0xE7037ED1A0B428DB)
_S11, _S27, _S30, _S31 = np.uint64(11), np.uint64(27), np.uint64(30), np.uint64(31)


@inline
def _mix(z):  # pragma: no cover - compiled
    """splitmix64's finaliser."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@inline
def uniform_row(seed, episode, step, stream, out):  # pragma: no cover - compiled
    """out (lanes,) uniforms in [0, 1) of (seed, episode, step, stream, lane), from the top
    53 bits of the hash; all counters uint64."""
    base = _mix(seed * _GOLDEN + _GOLDEN)
    base = _mix(base ^ (episode * _K_EP))
    base = _mix(base ^ (step * _K_STEP) ^ (stream * _K_STREAM))
    for j in range(out.shape[0]):
        bits = _mix(base ^ (np.uint64(j + 1) * _GOLDEN))
        out[j] = (bits >> _S11) * (1.0 / 2.0**53)


@inline
def box_muller_row(u, out):  # pragma: no cover - compiled
    """out (L,) standard normals from u (2 L,) uniforms: sqrt(-2 log(1 - u1)) cos(2 pi u2)
    (1 - u is in (0, 1]: the log is finite)."""
    lanes = out.shape[0]
    for j in range(lanes):
        out[j] = math.sqrt(-2.0 * math.log1p(-u[j])) * math.cos(2.0 * math.pi * u[lanes + j])


@jit
def uniform_batch(seeds, episode, step, stream, out):  # pragma: no cover - compiled
    """out (N, lanes); seeds, episode, step: (N,) uint64; stream: uint64."""
    for n in range(out.shape[0]):
        uniform_row(seeds[n], episode[n], step[n], stream, out[n])


@jit
def box_muller(u, out):  # pragma: no cover - compiled
    """out (N, L) standard normals from u (N, 2 L) uniforms."""
    for n in range(out.shape[0]):
        box_muller_row(u[n], out[n])
