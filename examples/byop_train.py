"""Bring your own policy: a plain Stable-Baselines3 script, not ``formation-env train``.

    python examples/byop_train.py [--timesteps 200000] [--seed 0] [--out model.zip]

Trains PPO on the native VecEnv (``formation_env.envs.sb3.make_vec_env``: 8 formations, one
slot per robot, one policy shared by the three robots) on the ``train`` scenario, acting
through the ``residual`` layer (a correction on top of adaptive compensation), and saves
the model as an ordinary SB3 zip, with no sidecar. Then (README, "Bring your own policy"):

    formation-env evaluate model.zip --algo ppo --layer residual --scenario paper --seeds 2
    formation-env benchmark --policy mine=model.zip --algo ppo --layer residual --scenario paper --seeds 2
"""

from __future__ import annotations

import argparse
import os

import torch
from stable_baselines3 import PPO

from formation_env.envs.sb3 import make_vec_env


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--timesteps", type=int, default=200_000, help="robot-slot steps (3 per formation step)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="model.zip", help="where to save the model")
    args = p.parse_args()
    if "OMP_NUM_THREADS" not in os.environ:  # small MLPs: a second intra-op thread only
        torch.set_num_threads(1)  # contends with the env (formation-env train does the same)
    env = make_vec_env(8, scenario="train", action_layer="residual")  # 24 robot slots
    # a small initial std: the untrained residual starts near the adaptive compensator
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=768, n_epochs=5, gamma=0.95,
                policy_kwargs={"log_std_init": -1.0, "net_arch": [64, 64]}, seed=args.seed, device="cpu")
    model.learn(args.timesteps)
    model.save(args.out)
    print(f"saved {args.out} ({model.num_timesteps} robot-slot steps)")


if __name__ == "__main__":
    main()
