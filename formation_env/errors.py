"""Exceptions raised by formation-env. Each names the problem it reports."""

from __future__ import annotations

from gymnasium.error import ResetNeeded as _GymResetNeeded

__all__ = ["ConfigError", "DegenerateFormationError", "FormationEnvError", "InputError", "ResetNeeded"]


class FormationEnvError(Exception):
    """Base class of every error formation-env raises on purpose."""


class ConfigError(FormationEnvError, ValueError):
    """A configuration value is unknown, out of range or inconsistent."""


class InputError(FormationEnvError, ValueError):
    """An array argument has the wrong shape, dtype or non-finite entries."""


class DegenerateFormationError(FormationEnvError, ValueError):
    """Robots are coincident or collinear, or a desired shape is not a triangle."""


class ResetNeeded(FormationEnvError, _GymResetNeeded, RuntimeError):
    """step() (or render()) before the first reset(), or after the episode ended.

    Also a ``gymnasium.error.ResetNeeded`` (what Gymnasium's OrderEnforcing raises) and a
    RuntimeError, so code catching either keeps working."""
