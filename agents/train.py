"""Train a learned compensation layer with Stable-Baselines3.

    formation-env train --algo ppo --layer residual [--timesteps N] [--seed S] [--out DIR]
                        [--config FILE.json] [--num-envs N] [--progress]

The policy is shared by the three robots (each robot one VecEnv slot, see
formation_env.sb3). It trains on the ``train`` scenario (random trajectories and shapes,
theta +-40 %, payloads, noise) and is evaluated periodically on a validation copy of the
same distribution with seeds of its own; the held-out test scenarios are never used here.
Outputs in DIR: ``best_model.zip`` (best validation return), ``final_model.zip``,
checkpoints, TensorBoard logs (``tb/``), ``evaluations.npz`` and ``best_model.json`` (the
sidecar: exact command, config, versions, seed).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["TrainConfig", "main", "train"]

VALIDATION_SEED = 500_000  # validation episodes; tests use >= 10**6, training 0..


@dataclass
class TrainConfig:
    """Everything a training run depends on (written to the sidecar)."""

    algo: str = "ppo"
    layer: str = "residual"
    timesteps: int = 3_000_000  # robot-slot steps (3 per formation step)
    num_envs: int = 16  # formations per VecEnv (48 slots)
    seed: int = 0
    scenario: str = "train"
    residual_base: str = "adaptive"
    residual_scale: tuple[float, float] = (0.2, 0.5)
    eval_every: int = 100_000  # slot steps
    eval_episodes: int = 8  # formations per evaluation
    checkpoints: int = 4
    torch_threads: int = 1
    # RewardWeights overrides. Default: velocity tracking weighted 1.0 (not the env's 0.1):
    # the compensation layer's job is tracking v_d, and with 0.1 a 3M-step residual run
    # did not beat its untrained start on the validation seeds (7.675 vs 7.668 IAE_P+IAE_S).
    reward: dict[str, float] = field(default_factory=lambda: {"velocity": 1.0})
    algo_kwargs: dict[str, Any] = field(default_factory=dict)

    def env_kwargs(self) -> dict[str, Any]:
        from formation_env.core import RewardWeights

        kw: dict[str, Any] = {"scenario": self.scenario, "action_layer": self.layer,
                              "reward": RewardWeights(**self.reward)}
        if self.layer == "residual":
            kw.update(residual_base=self.residual_base, residual_scale=tuple(self.residual_scale))
        return kw


#: Defaults per algorithm. PPO: a small initial std (log_std -1, std 0.37 of the action
#: range) so that the untrained residual starts near the base controller (residual policy
#: learning starts from the base; SB3 already initialises the mean head near 0), gamma 0.95
#: (a 2 s horizon for a velocity-tracking layer), 2 x 64 tanh layers.
ALGO_DEFAULTS: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 256, "batch_size": 1536, "n_epochs": 5, "learning_rate": 3e-4,
            "gamma": 0.95, "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0,
            "policy_kwargs": {"log_std_init": -1.0, "net_arch": [64, 64]}},
    "sac": {"learning_rate": 3e-4, "buffer_size": 300_000, "batch_size": 256, "gamma": 0.95,
            "train_freq": 1, "gradient_steps": 1, "learning_starts": 5_000,
            "policy_kwargs": {"log_std_init": -1.0, "net_arch": [64, 64]}},
}


def _versions() -> dict[str, str]:
    import gymnasium
    import numpy
    import stable_baselines3
    import torch

    import formation_env

    out = {"python": platform.python_version(), "formation_env": formation_env.__version__,
           "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__,
           "numpy": numpy.__version__, "gymnasium": gymnasium.__version__}
    try:
        out["git_commit"] = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                           cwd=Path(__file__).resolve().parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    return out


def sidecar(cfg: TrainConfig, command: list[str], extra: dict[str, Any] | None = None) -> dict[str, Any]:
    return {"command": "formation-env train " + shlex.join(command), "config": dataclasses.asdict(cfg),
            "versions": _versions(), "seed": cfg.seed, **(extra or {})}


def train(cfg: TrainConfig, out: Path, command: list[str] | None = None, progress: bool = False) -> Path:
    """Run one training; returns the path of the best model zip."""
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.vec_env import VecMonitor

    from formation_env.sb3 import make_vec_env

    if cfg.algo not in ALGO_DEFAULTS:
        raise SystemExit(f"unknown --algo {cfg.algo!r}; known: {', '.join(ALGO_DEFAULTS)}")
    if cfg.layer not in ("compensation", "residual"):
        raise SystemExit(f"unknown --layer {cfg.layer!r}; known: compensation, residual")
    torch.set_num_threads(cfg.torch_threads)
    out.mkdir(parents=True, exist_ok=True)
    venv = VecMonitor(make_vec_env(cfg.num_envs, **cfg.env_kwargs()))
    # the same validation episodes at every evaluation: the best model is picked by policy,
    # not by how hard that evaluation's random episodes happened to be
    eval_env = VecMonitor(make_vec_env(cfg.eval_episodes, eval_seed=VALIDATION_SEED, **cfg.env_kwargs()))
    kwargs = {**ALGO_DEFAULTS[cfg.algo], **cfg.algo_kwargs}
    algo = {"ppo": PPO, "sac": SAC}[cfg.algo]
    model = algo("MlpPolicy", venv, seed=cfg.seed, device="cpu", verbose=0,
                 tensorboard_log=str(out / "tb"), **kwargs)
    slots = venv.num_envs
    callbacks = [
        EvalCallback(eval_env, n_eval_episodes=3 * cfg.eval_episodes,
                     eval_freq=max(1, cfg.eval_every // slots), best_model_save_path=str(out),
                     log_path=str(out), deterministic=True, verbose=0),
        CheckpointCallback(save_freq=max(1, cfg.timesteps // max(cfg.checkpoints, 1) // slots),
                           save_path=str(out / "checkpoints"), name_prefix=f"{cfg.algo}_{cfg.layer}"),
    ]
    start = time.perf_counter()
    model.learn(cfg.timesteps, callback=callbacks, progress_bar=progress,
                tb_log_name=f"{cfg.algo}_{cfg.layer}")
    minutes = (time.perf_counter() - start) / 60
    model.save(out / "final_model.zip")
    best = out / "best_model.zip"
    if not best.exists():
        model.save(best)
    meta = sidecar(cfg, command or [], {
        "train_minutes": round(minutes, 2),
        "best_mean_reward": float(callbacks[0].best_mean_reward),
        # the defaults as they were for this run, so the record survives a change of defaults
        "resolved": {"algo_kwargs": kwargs,
                     "reward": dataclasses.asdict(cfg.env_kwargs()["reward"])},
    })
    (out / "best_model.json").write_text(json.dumps(meta, indent=2))
    return best


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(prog="formation-env train", description=__doc__.split("\n")[0])
    p.add_argument("--algo", choices=sorted(ALGO_DEFAULTS), default=None)
    p.add_argument("--layer", choices=["compensation", "residual"], default=None)
    p.add_argument("--timesteps", type=int, default=None, help="robot-slot steps")
    p.add_argument("--num-envs", type=int, default=None, help="formations per VecEnv")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--config", type=Path, default=None, help="JSON file of TrainConfig fields")
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/ALGO_LAYER_sSEED)")
    p.add_argument("--progress", action="store_true", help="show a progress bar (tqdm, rich)")
    args = p.parse_args(argv)
    cfg = TrainConfig()
    if args.config:
        data = json.loads(args.config.read_text())
        unknown = set(data) - {f.name for f in dataclasses.fields(TrainConfig)}
        if unknown:
            raise SystemExit(f"unknown config key(s) {sorted(unknown)} in {args.config}")
        cfg = dataclasses.replace(cfg, **data)
    for name in ("algo", "layer", "timesteps", "num_envs", "seed"):
        if getattr(args, name) is not None:
            cfg = dataclasses.replace(cfg, **{name: getattr(args, name)})
    out = args.out or Path("runs") / f"{cfg.algo}_{cfg.layer}_s{cfg.seed}"
    best = train(cfg, out, argv, progress=args.progress)
    print(f"best model: {best} (sidecar {best.with_suffix('.json')})")
    return 0
