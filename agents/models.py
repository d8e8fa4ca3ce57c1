"""The SB3 models formation-env trains and loads: the algorithms (a policy acting in the
env's Box actions) and the sidecar format written beside each model (docs/sidecar.md)."""

from __future__ import annotations

from collections.abc import Collection

from formation_env.errors import ConfigError

__all__ = ["SB3_ALGOS", "SIDECAR_FORMAT", "algo_class", "check_choice"]

#: SB3 algorithms whose policies act in a Box (the env's actions): ``train`` runs those of
#: its ALGO_DEFAULTS, ``evaluate`` and ``benchmark`` load any of them.
SB3_ALGOS = ("ppo", "sac", "a2c", "td3", "ddpg")
#: The sidecar's "format" (docs/sidecar.md); sidecars without one are format 1.
SIDECAR_FORMAT = 2


def check_choice(name: str, value: object, known: Collection[str]) -> str:
    """``value`` if it is one of ``known``, else ConfigError naming ``name``."""
    if not isinstance(value, str) or value not in known:
        raise ConfigError(f"unknown {name} {value!r}; known: {', '.join(known)}")
    return value


def algo_class(algo: str) -> type:
    """The SB3 class of ``algo`` (one of SB3_ALGOS), or ConfigError."""
    from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3

    classes = {"ppo": PPO, "sac": SAC, "a2c": A2C, "td3": TD3, "ddpg": DDPG}
    return classes[check_choice("algo", algo, SB3_ALGOS)]
