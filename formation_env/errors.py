"""Exceptions raised by formation-env. Each names the problem it reports."""

from __future__ import annotations

__all__ = ["ConfigError", "DegenerateFormationError", "FormationEnvError", "InputError"]


class FormationEnvError(Exception):
    """Base class of every error formation-env raises on purpose."""


class ConfigError(FormationEnvError, ValueError):
    """A configuration value is unknown, out of range or inconsistent."""


class InputError(FormationEnvError, ValueError):
    """An array argument has the wrong shape, dtype or non-finite entries."""


class DegenerateFormationError(FormationEnvError, ValueError):
    """Robots are coincident or collinear, or a desired shape is not a triangle."""
