"""The RL faces over one batched core (N formations), and what they share:

- :mod:`~formation_env.envs.core`: :class:`FormationCore`, the batched task every face wraps;
- :mod:`~formation_env.envs.kernels`: the compiled env step, stage by stage as Fig. 1;
- :mod:`~formation_env.envs.scenarios`: named tasks (plan + randomisation);
- :mod:`~formation_env.envs.parallel`: PettingZoo ``parallel_env`` / ``env`` (AEC);
- :mod:`~formation_env.envs.gym_env`: the centralised Gymnasium env (``gymnasium.make``);
- :mod:`~formation_env.envs.sb3`: the native Stable-Baselines3 VecEnv (``make_vec_env``);
- :mod:`~formation_env.envs.render`, :mod:`~formation_env.envs._rendering`: frames and video;
- :mod:`~formation_env.envs.warmup`: compile every kernel once.

The faces are loaded on first use (``formation_env.envs.make_vec_env`` imports SB3 then,
not at ``import formation_env.envs``).
"""

from __future__ import annotations

import importlib
from typing import Any

#: public name -> the submodule that defines it (loaded on first access, PEP 562)
_LAZY = {
    "FormationCore": "core", "RewardWeights": "core", "make_core": "core",
    "Scenario": "scenarios", "SCENARIOS": "scenarios", "get_scenario": "scenarios",
    "parallel_env": "parallel", "env": "parallel", "FormationParallelEnv": "parallel",
    "FormationGymEnv": "gym_env",
    "make_vec_env": "sb3", "FormationVecEnv": "sb3",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(f"formation_env.envs.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'formation_env.envs' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
