"""formation-env: three-unicycle formation control (multi-layer scheme with adaptive
dynamic compensation) as batched simulators and RL environments.

Importing this package is light: numpy and gymnasium (to register
``formation_env/Formation-v0``); no torch, SB3, PettingZoo or numba until used.
"""

from __future__ import annotations

from formation_env import geometry
from formation_env.errors import ConfigError, DegenerateFormationError, FormationEnvError, InputError
from formation_env.robots import PRESETS, ActuatorLimits, RobotParams, preset_theta
from formation_env.simulator import BatchSimulator, Randomization

__version__ = "0.1.0"


def parallel_env(**kwargs):
    """PettingZoo ParallelEnv of the formation task (see formation_env.parallel)."""
    from formation_env.parallel import parallel_env as make

    return make(**kwargs)


def env(**kwargs):
    """PettingZoo AEC view of :func:`parallel_env`."""
    from formation_env.parallel import env as make

    return make(**kwargs)


def _register() -> None:
    from gymnasium.envs.registration import register, registry

    if "formation_env/Formation-v0" not in registry:
        register(id="formation_env/Formation-v0", entry_point="formation_env.gym_env:FormationGymEnv")


_register()

__all__ = [
    "PRESETS",
    "ActuatorLimits",
    "BatchSimulator",
    "ConfigError",
    "DegenerateFormationError",
    "FormationEnvError",
    "InputError",
    "Randomization",
    "env",
    "parallel_env",
    "RobotParams",
    "geometry",
    "preset_theta",
]
