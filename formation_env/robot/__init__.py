"""Robot layer: the unicycle with the velocity-input dynamic model of eq. 8.

- :mod:`~formation_env.robot.params`: identified parameters theta (presets), actuator
  limits, :class:`RobotParams` (one row per robot: the robot count is the first dimension);
- :mod:`~formation_env.robot.dynamics`: eq. 8's coefficients and the RK4 step of eqs. 1 + 8;
- :mod:`~formation_env.robot.kernels`: their compiled implementation (numba, imported lazily).
"""

from formation_env.robot.dynamics import coefficients, rk4_step
from formation_env.robot.params import (
           PRESET_SOURCES,
           PRESETS,
           ActuatorLimits,
           RobotParams,
           preset_theta,
           validate_theta,
)

__all__ = ["PRESETS", "PRESET_SOURCES", "ActuatorLimits", "RobotParams", "coefficients", "preset_theta",
           "rk4_step", "validate_theta"]
