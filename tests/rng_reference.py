"""The counter hash of formation_env.sim.rng in plain Python integers: an independent reference
for the compiled RNG (uniforms in test_kernels.py, the ziggurat in test_throughput_paths.py)."""

MASK = (1 << 64) - 1
GOLDEN = 0x9E3779B97F4A7C15


def mix(z: int) -> int:
    """splitmix64's finaliser."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return z ^ (z >> 31)


def counter_base(seed: int, episode: int, step: int, stream: int) -> int:
    """The hash of (seed, episode, step, stream) that every lane's word starts from."""
    base = mix((seed * GOLDEN + GOLDEN) & MASK)
    base = mix(base ^ ((episode * 0xD6E8FEB86659FD93) & MASK))
    return mix(base ^ ((step * 0xA0761D6478BD642F) & MASK) ^ ((stream * 0xE7037ED1A0B428DB) & MASK))
