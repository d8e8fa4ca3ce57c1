"""Policies exported by ``train --backend rllib``: the shared RLModule's deterministic
action as TorchScript (observations (B, D) float32 -> actions (B, 2) in [-1, 1]; only torch
is needed to run one), and the loader ``evaluate`` uses for it and for an RLlib checkpoint
directory (that one needs Ray)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from formation_env.errors import ConfigError
from formation_env.files import atomic_path

__all__ = ["TorchPolicy", "actor", "export_policy", "load_torch_policy"]


class TorchPolicy:
    """An exported policy (TorchScript: observations (B, D) float32 -> actions (B, 2) in
    [-1, 1]) with the part of SB3's model interface that evaluation uses: ``predict`` and
    the spaces."""

    def __init__(self, module: Any, obs_dim: int) -> None:
        from gymnasium import spaces

        from formation_env.envs.core import OBS_CLIP

        self.module = module
        self.observation_space = spaces.Box(-OBS_CLIP, OBS_CLIP, (obs_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        """The policy's mean action (always deterministic), SB3's (actions, state) pair."""
        import torch

        with torch.no_grad():
            action = self.module(torch.as_tensor(np.asarray(obs, np.float32)))
        return action.numpy(), None


def actor(module: Any, obs_dim: int) -> Any:
    """A torch module: observations -> the RLlib module's deterministic (mean) action,
    clipped to the action Box as RLlib's env runner clips what it sends."""
    import torch

    class Actor(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.module = module
            self.register_buffer("obs_dim", torch.tensor(obs_dim))

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            # a diagonal Gaussian's inputs: [mean (2), log_std (2)]
            return self.module.forward_inference({"obs": obs})["action_dist_inputs"][..., :2].clamp(-1.0, 1.0)

    return Actor().eval()


def export_policy(module: Any, obs_dim: int, path: Path) -> None:
    """Write ``module``'s deterministic policy to ``path`` as TorchScript, atomically."""
    import torch

    with torch.no_grad():
        traced = torch.jit.trace(actor(module, obs_dim), torch.zeros(4, obs_dim))
    with atomic_path(path) as tmp:
        traced.save(str(tmp))


def load_torch_policy(path: Path) -> TorchPolicy:
    """The exported policy at ``path`` (a TorchScript file), or an RLlib checkpoint
    directory's shared module (needs Ray)."""
    import torch

    if path.is_dir():
        try:
            import ray.rllib  # noqa: F401
        except ImportError as exc:
            raise ConfigError(f"{path} is an RLlib checkpoint: loading it needs Ray (pip install "
                              "'formation-env[ray]'); or give its exported final_model.pt") from exc
        from ray.rllib.core.rl_module.rl_module import RLModule

        from formation_env.rllib import SHARED_POLICY

        module = RLModule.from_checkpoint(path / "learner_group" / "learner" / "rl_module" / SHARED_POLICY)
        obs_dim = int(module.observation_space.shape[0])
        return TorchPolicy(actor(module, obs_dim), obs_dim)
    module = torch.jit.load(str(path), map_location="cpu")
    return TorchPolicy(module, int(module.obs_dim))
