"""Compiled kernels of the simulator: the counter-based hash of :mod:`formation_env.sim.rng`
(its only implementation; see there) and the randomised start of episodes
(:func:`start_episodes`, for BatchSimulator.reset). Every hash operand is uint64 (numba,
like numpy, would turn uint64 op int64 into a float); the arithmetic wraps, as splitmix64
wants. Imported lazily (numba)."""

from __future__ import annotations

import math

import numpy as np

from formation_env._jit import inline, jit
from formation_env.geometry.kernels import wrap
from formation_env.robot.kernels import coefficients_row
from formation_env.sim.constants import (
    RESET_OFFSETS_PER_ROBOT,
    RESET_UNIFORMS_EVENT,
    RESET_UNIFORMS_PER_ROBOT,
    STREAM_OFFSET,
    STREAM_RESET,
)

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_K_EP = np.uint64(0xD6E8FEB86659FD93)
_K_STEP = np.uint64(0xA0761D6478BD642F)
_K_STREAM = np.uint64(0xE7037ED1A0B428DB)
_S11, _S27, _S30, _S31 = np.uint64(11), np.uint64(27), np.uint64(30), np.uint64(31)
_K_WORD = np.uint64(0x8CB92BA72F3D8DD7)  # the c-th 64-bit word of a lane (ziggurat retries)
_S8, _S9 = np.uint64(8), np.uint64(9)
_LOW8, _LOW52 = np.uint64(0xFF), np.uint64((1 << 52) - 1)


def _ziggurat_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Marsaglia & Tsang's ziggurat for the standard normal, 256 layers of equal area
    v = 4.92867323399e-3, base-strip edge r = 3.6541528853610088 (the constants numpy's
    own Generator.normal uses): k (acceptance bounds on a 52-bit magnitude), w (its
    scale), f = exp(-x_i^2 / 2) at the layer edges, and r."""
    import math

    r, v, m = 3.6541528853610088, 4.92867323399e-3, 2.0**52
    k, w, f = np.zeros(256, np.uint64), np.zeros(256), np.zeros(256)
    d = t = r
    q = v / math.exp(-0.5 * d * d)
    k[0], k[1] = np.uint64((d / q) * m), 0
    w[0], w[255] = q / m, d / m
    f[0], f[255] = 1.0, math.exp(-0.5 * d * d)
    for i in range(254, 0, -1):
        d = math.sqrt(-2.0 * math.log(v / d + math.exp(-0.5 * d * d)))
        k[i + 1] = np.uint64((d / t) * m)
        t = d
        f[i] = math.exp(-0.5 * d * d)
        w[i] = d / m
    return k, w, f, r


# frozen into the compiled code as constants (numba reads global arrays at compile time)
_ZIG_K, _ZIG_W, _ZIG_F, _ZIG_R = _ziggurat_tables()
_ZIG_INV_R = 1.0 / _ZIG_R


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
    base = _lane_base(seed, episode, step, stream)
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


@inline
def _lane_base(seed, episode, step, stream):  # pragma: no cover - compiled
    """The hash of (seed, episode, step, stream) that every lane of a draw starts from."""
    base = _mix(seed * _GOLDEN + _GOLDEN)
    base = _mix(base ^ (episode * _K_EP))
    return _mix(base ^ (step * _K_STEP) ^ (stream * _K_STREAM))


@inline
def _word(base, j, c):  # pragma: no cover - compiled
    """Word c (0, 1, ...) of lane j; word 0 is the bits of uniform_row's lane j."""
    return _mix(base ^ (np.uint64(j + 1) * _GOLDEN) ^ (np.uint64(c) * _K_WORD))


@inline
def ziggurat_row(seed, episode, step, stream, out, words):  # pragma: no cover - compiled
    """out (lanes,) standard normals of (seed, episode, step, stream, lane) by the ziggurat
    (numpy's Generator.normal algorithm: a layer from 8 bits, the sign from 1, a 52-bit
    magnitude; 99.3 % of draws take one word and no transcendental call). A rejected
    draw retries with the lane's next word, so each lane depends only on its own
    counters, as with :func:`uniform_row`. ~6x cheaper than Box-Muller's log1p and cos.

    words: (lanes,) uint64 scratch. Every lane's first word is hashed in one loop, then
    accepted in another with no exit (both loops the compiler can pipeline), and only
    the rare rejected lanes (0.7 %: ~1 row of 15 lanes in 10) go through the full algorithm,
    :func:`_ziggurat_lane`: the same numbers as that lane by lane, ~1.7x faster."""
    base = _lane_base(seed, episode, step, stream)
    lanes = out.shape[0]
    for j in range(lanes):
        words[j] = _word(base, j, 0)
    rejected = False
    for j in range(lanes):
        r = words[j]
        idx = r & _LOW8
        rabs = (r >> _S9) & _LOW52
        x = rabs * _ZIG_W[idx]
        out[j] = -x if ((r >> _S8) & np.uint64(1)) != 0 else x
        rejected |= rabs >= _ZIG_K[idx]
    if rejected:
        for j in range(lanes):
            r = words[j]
            if ((r >> _S9) & _LOW52) >= _ZIG_K[r & _LOW8]:
                out[j] = _ziggurat_lane(base, j)


@jit
def _ziggurat_lane(base, j):  # pragma: no cover - compiled
    """Lane j's normal by the whole ziggurat from its word 0 (a rejected first word goes
    on with words 1, 2, ...). Not inlined: the rare path stays out of the step's loop."""
    c = 0
    while True:
        r = _word(base, j, c)
        c += 1
        idx = int(r & _LOW8)
        negative = ((r >> _S8) & np.uint64(1)) != 0
        rabs = (r >> _S9) & _LOW52
        x = rabs * _ZIG_W[idx]
        if rabs < _ZIG_K[idx]:
            break
        if idx == 0:  # the tail beyond r: Marsaglia's exponential method
            while True:
                u1 = (_word(base, j, c) >> _S11) * (1.0 / 2.0**53)
                u2 = (_word(base, j, c + 1) >> _S11) * (1.0 / 2.0**53)
                c += 2
                xx = -_ZIG_INV_R * math.log1p(-u1)
                yy = -math.log1p(-u2)
                if yy + yy > xx * xx:
                    break
            x = _ZIG_R + xx
            break
        u = (_word(base, j, c) >> _S11) * (1.0 / 2.0**53)
        c += 1
        if (_ZIG_F[idx - 1] - _ZIG_F[idx]) * u + _ZIG_F[idx] < math.exp(-0.5 * x * x):
            break
    return -x if negative else x


@jit
def ziggurat_batch(seeds, episode, step, stream, out):  # pragma: no cover - compiled
    """out (N, lanes) standard normals; seeds, episode, step: (N,) uint64; stream: uint64."""
    words = np.empty(out.shape[1], np.uint64)
    for n in range(out.shape[0]):
        ziggurat_row(seeds[n], episode[n], step[n], stream, out[n], words)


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


# ------------------------------------------------------------------ episode starts
@jit
def any_pending(payload_at):  # pragma: no cover - compiled
    """True if some formation has a payload event ahead (payload_at (N,) >= 0): the
    simulator's flag after a reset, without numpy's temporary (N,) mask."""
    for n in range(payload_at.shape[0]):
        if payload_at[n] >= 0:
            return True
    return False


@jit
def start_episodes(idx, seeds, episodes, pose, vel, nominal, rand, state, theta, payload_at,
                   payload_factor, coef, steps):  # pragma: no cover - compiled
    """The randomised start of the episodes of formations ``idx`` (see BatchSimulator.reset).

    pose (m, R, 3), vel (m, R, 2), nominal (m, R, 6): per reset formation. rand = [theta
    scale, payload probability, payload time lo, hi [s], payload factor lo, hi, initial
    offset std x, y [m], psi [rad], dt [s]]. Draws: 6 R + 3 uniforms of (seed, episode,
    step 0, STREAM_RESET) (6 theta factors per robot, then payload happens / time / factor)
    and 3 R normals of STREAM_OFFSET (offsets). Writes state (5, N, R), theta, coef
    (N, R, 6), payload_at, payload_factor, steps (N,).
    """
    robots = state.shape[2]
    ev = RESET_UNIFORMS_PER_ROBOT * robots  # the payload event's three lanes follow the theta factors
    uni = np.empty(ev + RESET_UNIFORMS_EVENT)
    off = np.empty(RESET_OFFSETS_PER_ROBOT * robots)
    u_off = np.empty(2 * off.shape[0])
    zero = np.uint64(0)
    for j in range(idx.shape[0]):
        n = idx[j]
        uniform_row(seeds[n], episodes[n], zero, np.uint64(STREAM_RESET), uni)
        uniform_row(seeds[n], episodes[n], zero, np.uint64(STREAM_OFFSET), u_off)
        box_muller_row(u_off, off)
        for i in range(robots):
            for k in range(6):
                theta[n, i, k] = nominal[j, i, k] * (1.0 + rand[0] * (2.0 * uni[6 * i + k] - 1.0))
            coefficients_row(theta[n, i], coef[n, i])
            for c in range(3):
                state[c, n, i] = pose[j, i, c] + off[3 * i + c] * rand[6 + c]
            state[2, n, i] = wrap(state[2, n, i])
            state[3, n, i], state[4, n, i] = vel[j, i, 0], vel[j, i, 1]
        t_event = rand[2] + (rand[3] - rand[2]) * uni[ev + 1]
        payload_at[n] = int(math.ceil(t_event / rand[9] - 1e-9)) if uni[ev] < rand[1] else -1
        payload_factor[n] = rand[4] + (rand[5] - rand[4]) * uni[ev + 2]
        steps[n] = 0
