"""formation-env: three-unicycle formation control (multi-layer scheme with adaptive
dynamic compensation) as batched simulators and RL environments.

Importing this package is light: numpy and gymnasium (to register the Gymnasium ids of
:data:`GYM_IDS`, listed in :mod:`formation_env.envs.gym_env`); no torch, SB3, PettingZoo or numba
until used.
"""

from __future__ import annotations

from types import MappingProxyType

from formation_env import _aliases, geometry
from formation_env.errors import ConfigError, DegenerateFormationError, FormationEnvError, InputError
from formation_env.robot.params import PRESETS, ActuatorLimits, RobotParams, preset_theta
from formation_env.sim.simulator import BatchSimulator, Randomization

__version__ = "0.1.0"

_aliases.install(_aliases.MOVED)  # the flat layout's module paths (formation_env.sb3, ...)


def parallel_env(**kwargs):
    """PettingZoo ParallelEnv of the formation task (see formation_env.envs.parallel)."""
    from formation_env.envs.parallel import parallel_env as make

    return make(**kwargs)


def env(**kwargs):
    """PettingZoo AEC view of :func:`parallel_env`."""
    from formation_env.envs.parallel import env as make

    return make(**kwargs)


#: The registered Gymnasium ids and their FormationGymEnv arguments (what each is for:
#: :mod:`formation_env.envs.gym_env`). ``gymnasium.make(id, **overrides)`` takes any of its other
#: arguments too.
GYM_IDS: MappingProxyType[str, dict[str, str]] = MappingProxyType({
    "formation_env/Formation-v0": {},  # the paper's Section V task, velocity layer
    "formation_env/FormationVelocity-v0": {"scenario": "train", "action_layer": "velocity"},
    "formation_env/FormationCompensation-v0": {"scenario": "train", "action_layer": "compensation"},
    "formation_env/FormationResidual-v0": {"scenario": "train", "action_layer": "residual"},
    "formation_env/FormationPlanning-v0": {"scenario": "train_obstacles", "action_layer": "planning"},
})
#: Every id's TimeLimit: the env's own truncation, max_cycles = 60 s / Ts = 600 steps for
#: the paper-length scenarios, so the two end an episode at the same step (tested).
MAX_EPISODE_STEPS = 600
#: The ids whose scenario is longer (train_obstacles: 80 s, its corridors' length).
_LONGER = {"formation_env/FormationPlanning-v0": 800}


def _register() -> None:
    # entry points as strings: the env module (and numba, matplotlib) load at make(), not here
    from gymnasium.envs.registration import register, registry

    for env_id, kwargs in GYM_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point="formation_env.envs.gym_env:FormationGymEnv",
                     max_episode_steps=_LONGER.get(env_id, MAX_EPISODE_STEPS), kwargs=dict(kwargs))


_register()

__all__ = [
    "GYM_IDS",
    "MAX_EPISODE_STEPS",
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
