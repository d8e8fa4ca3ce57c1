"""Throughput of peer multi-agent simulators, for side-by-side comparison.

Peers are optional ("bench" extras): ``pip install mpe2 vmas``.

Each benchmark warms up, then runs ``repeats`` back-to-back timing windows of
``seconds / repeats`` each and reports the median rate. ``*_samples`` variants
return every window's rate. Run ``python benchmarks/peers.py`` to print both.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from typing import Any

# pygame (pulled in by mpe2) prints a banner on import unless this is set.
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

_POOL = 64  # pre-sampled action sets, cycled through during timing


def _require(module: str, package: str) -> Any:
    """Import ``module`` or raise an ImportError telling how to install it."""
    try:
        return __import__(module, fromlist=["_"])
    except ImportError as exc:
        raise ImportError(
            f"peer benchmark needs '{package}': pip install {package} "
            f"(or install the 'bench' extras: pip install mpe2 vmas)"
        ) from exc


def _windows(step: Callable[[], int], seconds: float, repeats: int,
             clock: Callable[[], float] = time.perf_counter) -> list[float]:
    """Time ``repeats`` windows of ``seconds / repeats``; ``step`` returns env-steps done."""
    window = seconds / repeats
    rates: list[float] = []
    for _ in range(repeats):
        count = 0
        start = clock()
        end = start + window
        while True:
            count += step()
            now = clock()
            if now >= end:
                break
        rates.append(count / (now - start))
    return rates


def mpe2_stepper(warmup_steps: int = 200, seed: int = 0) -> tuple[Callable[[], int], Callable[[], None]]:
    """(step, close) of one mpe2 ``simple_spread_v3.parallel_env()``: default settings (3
    agents, discrete actions, max_cycles=25); one step = every live agent acts once, the env
    reset when all agents are done; actions from a pool sampled up front (sampling cost
    excluded); ``warmup_steps`` done before it returns. ``step`` returns the env-steps done (1)."""
    simple_spread_v3 = _require("mpe2.simple_spread_v3", "mpe2")
    env = simple_spread_v3.parallel_env()
    env.reset(seed=seed)
    for i, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(seed + i)
    pool = [{a: env.action_space(a).sample() for a in env.possible_agents} for _ in range(_POOL)]
    idx = 0

    def step() -> int:
        nonlocal idx
        acts = pool[idx % _POOL]
        idx += 1
        env.step({a: acts[a] for a in env.agents})
        if not env.agents:
            env.reset()
        return 1

    for _ in range(warmup_steps):
        step()
    return step, env.close


def mpe2_simple_spread_steps_per_sec_samples(
    seconds: float = 3.0, repeats: int = 5, warmup_steps: int = 200, seed: int = 0
) -> list[float]:
    """Env-steps/s of each timing window for mpe2 ``simple_spread_v3`` (:func:`mpe2_stepper`)."""
    step, close = mpe2_stepper(warmup_steps, seed)
    try:
        return _windows(step, seconds, repeats)
    finally:
        close()


def mpe2_simple_spread_steps_per_sec(seconds: float = 3.0, repeats: int = 5) -> float:
    """Median env-steps/s for mpe2 simple_spread (see the ``_samples`` variant)."""
    return statistics.median(mpe2_simple_spread_steps_per_sec_samples(seconds, repeats))


def vmas_stepper(
    num_envs: int = 4096,
    threads: int | None = 1,
    warmup_steps: int = 5,
    seed: int = 0,
    n_agents: int = 3,
    spawn: float | None = None,
) -> tuple[Callable[[], int], Callable[[], None]]:
    """(step, close) of VMAS navigation: ``n_agents`` (3: the formation's robots), CPU,
    continuous actions, batched ``num_envs``, infinite horizon (``max_steps=None``) and no
    resets, as in VMAS's own benchmarks; random action tensors made up front; ``step``
    returns the env-steps done (``num_envs``). ``threads`` sets ``torch.set_num_threads``
    until ``close`` restores it (``None`` leaves torch's setting alone). ``spawn``: the
    scenario's ``world_spawning_x`` = ``world_spawning_y`` [m] (None: its default, 1: 24
    agents and their goals do not fit there, its rejection sampling never ends)."""
    vmas = _require("vmas", "vmas")
    import torch

    old_threads = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)

    def close() -> None:
        torch.set_num_threads(old_threads)

    try:
        env = vmas.make_env(
            scenario="navigation",
            num_envs=num_envs,
            device="cpu",
            continuous_actions=True,
            seed=seed,
            n_agents=n_agents,
            **({} if spawn is None else {"world_spawning_x": spawn, "world_spawning_y": spawn}),
        )
        env.reset()
        pool = [env.get_random_actions() for _ in range(8)]
        idx = 0

        def step() -> int:
            nonlocal idx
            with torch.no_grad():
                # env.step may unsqueeze 1-D actions in place; ours are 2-D, so reuse is safe.
                env.step(list(pool[idx % len(pool)]))
            idx += 1
            return num_envs

        for _ in range(warmup_steps):
            step()
    except BaseException:
        close()
        raise
    return step, close


def vmas_navigation_steps_per_sec_samples(
    num_envs: int = 4096,
    seconds: float = 3.0,
    threads: int | None = 1,
    repeats: int = 5,
    warmup_steps: int = 5,
    seed: int = 0,
    n_agents: int = 3,
    spawn: float | None = None,
) -> list[float]:
    """Env-steps/s (``num_envs * steps / time``) of each timing window for VMAS navigation
    (:func:`vmas_stepper`: its settings and arguments)."""
    step, close = vmas_stepper(num_envs, threads, warmup_steps, seed, n_agents, spawn)
    try:
        return _windows(step, seconds, repeats)
    finally:
        close()


def vmas_navigation_steps_per_sec(
    num_envs: int = 4096, seconds: float = 3.0, threads: int | None = 1, repeats: int = 5,
    n_agents: int = 3, spawn: float | None = None,
) -> float:
    """Median env-steps/s for VMAS navigation (see the ``_samples`` variant)."""
    return statistics.median(
        vmas_navigation_steps_per_sec_samples(num_envs, seconds, threads, repeats, n_agents=n_agents,
                                              spawn=spawn)
    )


if __name__ == "__main__":
    mpe = mpe2_simple_spread_steps_per_sec_samples()
    print(
        f"mpe2 simple_spread_v3 (1 env):        {statistics.median(mpe):>12,.0f} steps/s"
        f"  samples={[round(r) for r in mpe]}"
    )
    vm = vmas_navigation_steps_per_sec_samples()
    print(
        f"vmas navigation (4096 envs, 1 thread): {statistics.median(vm):>12,.0f} env-steps/s"
        f"  samples={[round(r) for r in vm]}"
    )
