"""formation-env: three-unicycle formation control (multi-layer scheme with adaptive
dynamic compensation) as batched simulators and RL environments.

Importing this package is cheap: numpy only (no torch, no SB3).
"""

from __future__ import annotations

from formation_env import geometry
from formation_env.errors import ConfigError, DegenerateFormationError, FormationEnvError, InputError
from formation_env.robots import PRESETS, ActuatorLimits, RobotParams, preset_theta
from formation_env.simulator import BatchSimulator, Randomization

__version__ = "0.1.0"

__all__ = [
    "PRESETS",
    "ActuatorLimits",
    "BatchSimulator",
    "ConfigError",
    "DegenerateFormationError",
    "FormationEnvError",
    "InputError",
    "Randomization",
    "RobotParams",
    "geometry",
    "preset_theta",
]
