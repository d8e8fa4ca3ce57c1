"""The env's share of SB3 PPO training wall time (issue 12's acceptance: <= 10 %).

    python benchmarks/sb3_env_share.py [--timesteps 196608] [--num-envs 16] [--layer residual]
        [--scenario train] [--repeats 3]

PPO with ``formation-env train``'s settings (agents.runs.ALGO_DEFAULTS["ppo"], torch one
thread, CPU) on ``make_vec_env(num_envs, scenario, action_layer)`` with the training
config's env settings (TrainConfig: reward weights, noise method). The env's time is what
its ``reset`` and ``step_wait`` take (auto-resets and infos included), summed over
``model.learn``; the share is that over the wall time of ``learn``. Medians over
``--repeats`` runs, each a fresh model (seed 0, 1, ...).
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time

import torch
from stable_baselines3 import PPO

from agents.runs import ALGO_DEFAULTS, TrainConfig
from formation_env.envs.sb3 import make_vec_env


def share(timesteps: int, num_envs: int, layer: str, scenario: str, seed: int) -> tuple[float, float]:
    """(env seconds, learn wall seconds) of one PPO run."""
    cfg = TrainConfig(layer=layer, scenario=scenario, num_envs=num_envs, seed=seed).validated()
    venv = make_vec_env(cfg.num_envs, **cfg.env_kwargs())
    spent = [0.0]
    for name in ("reset", "step_wait"):
        inner = getattr(venv, name)

        def timed(*args, _inner=inner, **kwargs):
            start = time.perf_counter()
            try:
                return _inner(*args, **kwargs)
            finally:
                spent[0] += time.perf_counter() - start

        setattr(venv, name, timed)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **copy.deepcopy(ALGO_DEFAULTS["ppo"]))
    start = time.perf_counter()
    model.learn(total_timesteps=timesteps)
    return spent[0], time.perf_counter() - start


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--timesteps", type=int, default=4 * 256 * 48 * 4, help="robot-slot steps per run")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--layer", default="residual", choices=("compensation", "residual"))
    p.add_argument("--scenario", default="train")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    share(256 * 3 * args.num_envs, args.num_envs, args.layer, args.scenario, 99)  # compiled, warm
    runs = [share(args.timesteps, args.num_envs, args.layer, args.scenario, s) for s in range(args.repeats)]
    for env_s, wall in runs:
        print(f"  env {env_s:6.2f} s of {wall:6.2f} s wall: {100 * env_s / wall:5.1f} %")
    print(f"median env share, PPO on make_vec_env({args.num_envs}, scenario={args.scenario!r}, "
          f"action_layer={args.layer!r}): {statistics.median(100 * e / w for e, w in runs):.1f} %")


if __name__ == "__main__":
    main()
