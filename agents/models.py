"""The SB3 models formation-env trains and loads: the algorithms (a policy acting in the
env's Box actions) and the sidecar format written beside each model (docs/sidecar.md)."""

from __future__ import annotations

from collections.abc import Collection

from formation_env.errors import ConfigError

__all__ = ["RECURRENT_ALGOS", "SB3_ALGOS", "SIDECAR_FORMAT", "algo_class", "check_choice", "policy_name"]

#: SB3 algorithms whose policies act in a Box (the env's actions): ``train`` runs those of
#: its ALGO_DEFAULTS, ``evaluate`` and ``benchmark`` load any of them. ``recurrent_ppo`` is
#: sb3-contrib's RecurrentPPO (an LSTM policy; sb3-contrib comes with the zoo extra).
SB3_ALGOS = ("ppo", "sac", "a2c", "td3", "ddpg", "recurrent_ppo")
#: those whose policies carry a state (predict takes and returns it, with episode starts)
RECURRENT_ALGOS = frozenset({"recurrent_ppo"})
#: The sidecar's "format" (docs/sidecar.md); sidecars without one are format 1.
SIDECAR_FORMAT = 2


def check_choice(name: str, value: object, known: Collection[str]) -> str:
    """``value`` if it is one of ``known``, else ConfigError naming ``name``."""
    if not isinstance(value, str) or value not in known:
        raise ConfigError(f"unknown {name} {value!r}; known: {', '.join(known)}")
    return value


def algo_class(algo: str) -> type:
    """The SB3 class of ``algo`` (one of SB3_ALGOS), or ConfigError (also when
    recurrent_ppo's sb3-contrib is not installed)."""
    check_choice("algo", algo, SB3_ALGOS)
    if algo == "recurrent_ppo":
        try:
            from sb3_contrib import RecurrentPPO
        except ImportError:
            raise ConfigError("algo recurrent_ppo needs sb3-contrib: pip install sb3-contrib (or the zoo "
                              "extra)") from None
        return RecurrentPPO
    from stable_baselines3 import A2C, DDPG, PPO, SAC, TD3

    return {"ppo": PPO, "sac": SAC, "a2c": A2C, "td3": TD3, "ddpg": DDPG}[algo]


def policy_name(algo: str) -> str:
    """The policy alias ``train`` builds ``algo``'s model with: an MLP, or an LSTM + MLP."""
    return "MlpLstmPolicy" if algo in RECURRENT_ALGOS else "MlpPolicy"
