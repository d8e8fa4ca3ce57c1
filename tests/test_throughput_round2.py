"""Round 2 of the throughput work: the compiled random_plan gives the numpy form's plans
bit for bit (a frozen copy of that form is kept here as the reference)."""

from __future__ import annotations

import numpy as np
import pytest

from formation_env import planning as P
from formation_env.sim.rng import STREAM_RESET, uniform


def _numpy_random_plan(seeds: np.ndarray, episodes: np.ndarray, families: tuple[str, ...],
                       m: int = 4, v: tuple[float, float] = (0.1, 0.4), r_min: float = 1.5,
                       box: float = 2.0, sides: tuple[float, float] = (0.6, 1.6),
                       angles: tuple[float, float] = (np.pi / 8, np.pi / 2),
                       gap: tuple[float, float] = (8.0, 30.0)) -> tuple[np.ndarray, ...]:
    """random_plan's arithmetic as it was in numpy (before the kernel), arrays only."""
    count = seeds.size
    u = uniform(seeds, episodes, P._PLAN_STEP, STREAM_RESET, P._L_SCHEDULE + m + 3 * (m + 1))

    def lane(j: int, lo: float = 0.0, hi: float = 1.0) -> np.ndarray:
        return lo + (hi - lo) * u[:, j]

    family = np.minimum((u[:, P._L_FAMILY] * len(families)).astype(np.intp), len(families) - 1)
    names = np.asarray(families)[family]
    start = box * (2.0 * u[:, P._L_START:P._L_START + 2] - 1.0)
    rot = lane(P._L_ROT, 0.0, 2.0 * np.pi)
    cos_r, sin_r = np.cos(rot), np.sin(rot)
    speed = lane(P._L_SPEED, *v)
    phase0 = lane(P._L_PHASE, 0.0, 2.0 * np.pi)
    k_terms = P._SMOOTH_TERMS
    amp, freq, phase = np.zeros((3, count, 2, k_terms))
    velocity = np.zeros((count, 2))
    is_c = names == "circle"
    radius = lane(P._L_RADIUS, r_min, 3.0 * r_min)
    w_c = np.where(u[:, P._L_DIR] < 0.5, 1.0, -1.0) * speed / radius
    amp[is_c, :, 0] = radius[is_c, None]
    freq[is_c, :, 0] = w_c[is_c, None]
    phase[is_c, 0, 0] = phase0[is_c] + np.pi / 2.0
    phase[is_c, 1, 0] = phase0[is_c]
    is_l = names == "lemniscate"
    ratio = lane(P._L_RATIO, *P._LEMNISCATE_RATIO)
    a_l = lane(P._L_SIZE, 1.0, 1.5) * P._LEMNISCATE_CURVATURE * r_min
    b_l = ratio * a_l
    w_l = speed / np.hypot(a_l, 2.0 * b_l)
    amp[is_l, 0, 0], amp[is_l, 1, 0] = (a_l * cos_r)[is_l], (a_l * sin_r)[is_l]
    amp[is_l, 0, 1], amp[is_l, 1, 1] = (-b_l * sin_r)[is_l], (b_l * cos_r)[is_l]
    freq[is_l, :, 0] = w_l[is_l, None]
    freq[is_l, :, 1] = 2.0 * w_l[is_l, None]
    phase[is_l, :, 0] = phase0[is_l, None]
    phase[is_l, :, 1] = 2.0 * phase0[is_l, None]
    is_line = names == "line"
    velocity[is_line] = (speed[:, None] * np.stack([cos_r, sin_r], axis=1))[is_line]
    is_s = names == "smooth"
    drift = speed / np.sqrt(1.0 + P._SMOOTH_SLOPE**2)
    lanes = u[:, P._L_SMOOTH:P._L_SCHEDULE].reshape(count, 3, k_terms)
    w_s = P._SMOOTH_FREQ[0] + (P._SMOOTH_FREQ[1] - P._SMOOTH_FREQ[0]) * lanes[:, 0]
    weight = 0.1 + 0.9 * lanes[:, 1]
    scale = lane(P._L_SCALE, 0.25, 1.0) * np.minimum(
        P._SMOOTH_SLOPE * drift / np.sum(weight * w_s, axis=1),
        drift**2 / r_min / np.sum(weight * w_s**2, axis=1),
    )
    a_s = scale[:, None] * weight
    velocity[is_s] = (drift[:, None] * np.stack([cos_r, sin_r], axis=1))[is_s]
    amp[is_s, 0], amp[is_s, 1] = (-a_s * sin_r[:, None])[is_s], (a_s * cos_r[:, None])[is_s]
    freq[is_s] = w_s[is_s, None]
    phase[is_s] = 2.0 * np.pi * lanes[is_s, None, 2]
    offset = start - np.sum(amp * np.sin(phase), axis=-1)
    gaps = gap[0] + (gap[1] - gap[0]) * u[:, P._L_SCHEDULE:P._L_SCHEDULE + m]
    raw = u[:, P._L_SCHEDULE + m:].reshape(count, m + 1, 3)
    shapes = np.empty_like(raw)
    shapes[..., :2] = sides[0] + (sides[1] - sides[0]) * raw[..., :2]
    shapes[..., 2] = angles[0] + (angles[1] - angles[0]) * raw[..., 2]
    return names, offset, velocity, amp, freq, phase, np.cumsum(gaps, axis=1), shapes


@pytest.mark.parametrize("families", [P.FAMILIES, ("circle", "line", "smooth"), ("lemniscate",),
                                      ("smooth",)])
@pytest.mark.parametrize("count", [1, 37, 2000])
def test_compiled_random_plan_is_the_numpy_one_bit_for_bit(families: tuple[str, ...], count: int) -> None:
    seeds = np.arange(count, dtype=np.uint64) * np.uint64(7919) + np.uint64(count)
    episodes = np.arange(count, dtype=np.uint64) % np.uint64(5)
    plan = P.random_plan(seeds, episodes, families)
    ref = _numpy_random_plan(seeds, episodes, families)
    got = (plan.family, plan.path.offset, plan.path.velocity, plan.path.amplitude, plan.path.frequency,
           plan.path.phase, plan.shape.times, plan.shape.shapes)
    for name, a, b in zip(("family", "offset", "velocity", "amplitude", "frequency", "phase", "times",
                           "shapes"), got, ref, strict=True):
        assert a.shape == b.shape, name
        assert np.array_equal(a, b), name
        if a.dtype.kind == "f":  # the same bits, signs of zeros included
            assert np.array_equal(np.signbit(a), np.signbit(b)), name


def test_compiled_random_plan_other_ranges_and_switches() -> None:
    seeds = np.arange(300, dtype=np.uint64)
    episodes = np.full(300, 3, dtype=np.uint64)
    kw = dict(speed_range=(0.2, 0.9), min_turn_radius=0.7, start_box=5.0, side_range=(0.3, 2.0),
              angle_range=(0.2, 2.5), switch_gap=(3.0, 9.0))
    for m in (0, 1, 7):
        plan = P.random_plan(seeds, episodes, num_switches=m, **kw)
        ref = _numpy_random_plan(seeds, episodes, P.FAMILIES, m=m, v=(0.2, 0.9), r_min=0.7, box=5.0,
                                 sides=(0.3, 2.0), angles=(0.2, 2.5), gap=(3.0, 9.0))
        for a, b in zip((plan.path.offset, plan.path.amplitude, plan.path.phase, plan.shape.times,
                         plan.shape.shapes), (ref[1], ref[3], ref[5], ref[6], ref[7]), strict=True):
            assert np.array_equal(a, b)


def test_random_plans_pass_the_path_check_they_skip() -> None:
    """random_plan builds its path without SinusoidPath's speed check when its speed bound
    (_MIN_SPEED_FRACTION x the low speed) clears MIN_PATH_SPEED; the check passes anyway."""
    for families, lo in ((P.FAMILIES, 0.1), (("lemniscate",), 1e-4), (("smooth",), 0.05)):
        plan = P.random_plan(np.arange(3000, dtype=np.uint64), 2, families, speed_range=(lo, 4 * lo))
        p = plan.path
        P.SinusoidPath(p.offset, p.velocity, p.amplitude, p.frequency, p.phase)  # raises if not
        speed = np.hypot(*p.evaluate(np.full(3000, 17.0))[1].T)
        assert speed.min() > P._MIN_SPEED_FRACTION * lo


def test_random_plan_below_the_bound_still_checks() -> None:
    """Speeds under MIN_PATH_SPEED: the plan goes through the check, which refuses it."""
    from formation_env.errors import ConfigError

    with pytest.raises(ConfigError):
        P.random_plan(np.arange(4, dtype=np.uint64), 0, ("line",), speed_range=(1e-7, 2e-7))


def _rollout(num_threads: int, scenario: str, layer: str, n: int = 37, steps: int = 120) -> list[np.ndarray]:
    from formation_env.envs.core import FormationCore

    core = FormationCore(n, scenario=scenario, action_layer=layer, num_threads=num_threads)
    core.reset(seed=3)
    rng = np.random.default_rng(1)
    out = []
    for _ in range(steps):
        obs, reward, term, trunc, _ = core.step(rng.uniform(-1.5, 1.5, (n, 3, 2)))
        out += [obs, reward, term, trunc]
        done = np.flatnonzero(term | trunc)
        if done.size:
            out.append(core.reset(indices=done))
    out += [core.sim._state.copy(), *(b.copy() for b in core.records.signals),
            *(b.copy() for b in core.outputs)]
    core.close()
    return out


@pytest.mark.parametrize("scenario", ["train", "test_trajectories", "test_noise", "test_payload"])
@pytest.mark.parametrize("layer", ["velocity", "compensation", "residual"])
def test_threads_give_the_same_bits(scenario: str, layer: str) -> None:
    ref = _rollout(1, scenario, layer)
    for threads in (2, 3):
        got = _rollout(threads, scenario, layer)
        assert len(got) == len(ref)
        for a, b in zip(got, ref, strict=True):
            assert a.tobytes() == b.tobytes()


def test_num_threads_checked_capped_and_closable() -> None:
    from formation_env.envs.core import FormationCore
    from formation_env.envs.sb3 import make_vec_env
    from formation_env.errors import ConfigError

    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ConfigError):
            FormationCore(4, num_threads=bad)
    core = FormationCore(2, num_threads=8)  # no more ranges than formations
    assert core._ranges == ((0, 1), (1, 2))
    core.reset(seed=0)
    a = core.step(np.zeros((2, 3, 2)))[0]
    core.close()  # then one thread, same numbers
    core.reset(seed=0)
    assert core.step(np.zeros((2, 3, 2)))[0].tobytes() == a.tobytes()
    env = make_vec_env(5, num_threads=2)
    env.reset()
    env.step(np.zeros((15, 2)))
    env.close()
