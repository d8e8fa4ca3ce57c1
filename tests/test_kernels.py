"""The compiled kernels' counter-based RNG (the cache key: test_jit.py)."""

import numpy as np

from formation_env import rng

MASK = (1 << 64) - 1


def _splitmix_reference(seed, episode, step, stream, lane):
    """The hash of formation_env.rng in plain Python integers (independent of numba/numpy)."""
    def mix(z):
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
        return z ^ (z >> 31)

    golden = 0x9E3779B97F4A7C15
    base = mix((seed * golden + golden) & MASK)
    base = mix(base ^ ((episode * 0xD6E8FEB86659FD93) & MASK))
    base = mix(base ^ ((step * 0xA0761D6478BD642F) & MASK) ^ ((stream * 0xE7037ED1A0B428DB) & MASK))
    return (mix(base ^ (((lane + 1) * golden) & MASK)) >> 11) / 2.0**53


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
