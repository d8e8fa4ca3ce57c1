"""The observation layout as data: which fields, where, how scaled, in which action layers.

One table, :data:`formation_env.envs.constants.OBS_FIELDS`, is the source: the compiled
step writes at its offsets, :func:`obs_dim` sizes the spaces, :func:`table` is the
docstring's table (the faces' docstrings carry it; a test holds them equal) and
``tests/test_observation.py`` checks every index against the layers' signals.

Per robot, with the default Pioneer limits (scales are the robot's limits in general):

>>> print(table())  # doctest: +SKIP
| index | quantity | scaling |
...
"""

from __future__ import annotations

from dataclasses import dataclass

from formation_env.envs import constants
from formation_env.envs.action_layers import ACTION_LAYERS

__all__ = ["FIELDS", "ObsField", "fields", "obs_dim", "table"]


@dataclass(frozen=True)
class ObsField:
    """One field of the per-robot observation."""

    name: str
    #: first index and number of entries
    offset: int
    size: int
    #: which action layers have it: "all", "control" (those that run the control layer) or
    #: "base" (those with a compensator under the action)
    group: str
    quantity: str
    #: how it is scaled ("/ [u_max, w_max]": divided by those; "-": dimensionless)
    scaling: str
    #: clipped to +- OBS_CLIP
    clipped: bool

    @property
    def index(self) -> slice:
        """The field's entries in a per-robot observation vector."""
        return slice(self.offset, self.offset + self.size)


def _fields() -> tuple[ObsField, ...]:
    out = tuple(ObsField(name, constants.OBS_OFFSET[name], size, group, quantity, scaling, clipped)
                for name, size, group, quantity, scaling, clipped in constants.OBS_FIELDS)
    for layer in ACTION_LAYERS:  # each layer's fields are a prefix: one offset per field
        has = [_has(layer, f) for f in out]
        if has != sorted(has, reverse=True):
            raise AssertionError(f"the fields of {layer!r} are not a prefix of OBS_FIELDS")
    return out


def _has(layer: str, field: ObsField) -> bool:
    entry = ACTION_LAYERS[layer]
    return {"all": True, "control": entry.runs_control, "base": entry.has_base}[field.group]


#: Every field, in order.
FIELDS = _fields()


def fields(layer: str) -> tuple[ObsField, ...]:
    """The fields of ``layer``'s observation (a ConfigError for an unknown layer)."""
    ACTION_LAYERS.resolve(layer, "action_layer")
    return tuple(f for f in FIELDS if _has(layer, f))


def obs_dim(layer: str) -> int:
    """Entries per robot of ``layer``'s observation."""
    return sum(f.size for f in fields(layer))


def table() -> str:
    """The layout as a markdown table (index, quantity, scaling), as the docstrings show it."""
    rows = ["| index | quantity | scaling |", "|---|---|---|"]
    for f in FIELDS:
        last = f.offset + f.size - 1
        rows.append(f"| {f.offset}-{last} | {f.quantity} | {f.scaling} |")
    return "\n".join(rows)
