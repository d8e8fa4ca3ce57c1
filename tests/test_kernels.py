"""The compiled kernels' counter-based RNG (the cache key: test_jit.py)."""

import numpy as np
from rng_reference import GOLDEN, MASK, counter_base, mix

from formation_env.sim import rng


def _splitmix_reference(seed, episode, step, stream, lane):
    """The uniform of formation_env.sim.rng in plain Python integers (independent of numba/numpy)."""
    base = counter_base(seed, episode, step, stream)
    return (mix(base ^ (((lane + 1) * GOLDEN) & MASK)) >> 11) / 2.0**53


def test_uniforms_are_the_documented_hash():
    seeds = np.array([0, 1, 12345, 2**63 + 7, 2**64 - 1], dtype=np.uint64)
    episodes = np.array([0, 3, 1, 9, 2**40], dtype=np.uint64)
    got = rng.uniform(seeds, episodes, 17, rng.STREAM_NOISE, 4)
    for n in range(seeds.size):
        for lane in range(4):
            assert got[n, lane] == _splitmix_reference(int(seeds[n]), int(episodes[n]), 17,
                                                       rng.STREAM_NOISE, lane)


def test_normals_are_box_muller_of_those_uniforms_and_look_normal():
    seeds = np.arange(20000, dtype=np.uint64)
    z = rng.normal(seeds, 0, 0, rng.STREAM_OFFSET, 3)
    u = rng.uniform(seeds, 0, 0, rng.STREAM_OFFSET, 6)
    np.testing.assert_allclose(z, np.sqrt(-2 * np.log1p(-u[:, :3])) * np.cos(2 * np.pi * u[:, 3:]),
                               rtol=1e-12, atol=1e-14)
    assert abs(z.mean()) < 0.02 and abs(z.std() - 1) < 0.02



def test_the_ziggurat_tables_are_layers_of_equal_area():
    """Marsaglia & Tsang's construction (the algorithm: test_throughput_paths.py): layer i
    (1..255) is a rectangle of width x_i = w[i] 2**52 and height f[i-1] - f[i], f = exp(-x^2/2),
    each of area v; the base strip (width r to height f(r)) plus the tail beyond r is v too
    (sampled as a strip of width q = w[0] 2**52), and k[i] / 2**52 = x_{i-1} / x_i is the
    part of a layer under the curve for sure."""
    import math

    from formation_env.sim.kernels import _ZIG_F, _ZIG_K, _ZIG_R, _ZIG_W

    v, x = 4.92867323399e-3, _ZIG_W * 2.0**52
    areas = x[1:] * (_ZIG_F[:-1] - _ZIG_F[1:])
    np.testing.assert_allclose(areas, v, rtol=1e-6)
    np.testing.assert_allclose(_ZIG_F[1:], np.exp(-0.5 * x[1:] ** 2), rtol=1e-12)
    assert _ZIG_F[0] == 1.0 and abs(x[0] * math.exp(-0.5 * _ZIG_R**2) - v) < 1e-15  # base: q f(r) = v
    base = _ZIG_R * math.exp(-0.5 * _ZIG_R**2) + math.sqrt(math.pi / 2) * math.erfc(_ZIG_R / math.sqrt(2))
    assert abs(base - v) < 1e-9
    np.testing.assert_allclose(_ZIG_K[2:] / 2.0**52, x[1:-1] / x[2:], rtol=1e-12)
    assert x[255] == _ZIG_R and _ZIG_K[1] == 0
