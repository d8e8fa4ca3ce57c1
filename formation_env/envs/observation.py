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

import numpy as np

from formation_env.envs import constants
from formation_env.envs.action_layers import ACTION_LAYERS

__all__ = ["DEFAULT_LIDAR_RAYS", "DEFAULT_OBSTACLE_OBS", "FIELDS", "HISTORY_FIELDS", "ObsField",
           "extra_fields", "fields", "frame_dim", "history_fields", "history_index", "obs_dim", "table"]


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


def frame_dim(layer: str) -> int:
    """Entries per robot of ``layer``'s observation without history (what the step writes)."""
    return sum(f.size for f in fields(layer))


def table() -> str:
    """The layout as a markdown table (index, quantity, scaling), as the docstrings show it."""
    rows = ["| index | quantity | scaling |", "|---|---|---|"]
    for f in FIELDS:
        last = f.offset + f.size - 1
        rows.append(f"| {f.offset}-{last} | {f.quantity} | {f.scaling} |")
    return "\n".join(rows)


#: What ``obs_history`` keeps of past frames (those the layer has): the measured velocity,
#: the action taken (v_ref itself at the compensation layer, the residual's share under
#: one), v_d and the base compensator's v_ref: enough to see how the robot answered its
#: commands (eq. 8), which is what an adapting compensator needs.
HISTORY_FIELDS = ("velocity", "prev_action", "v_d", "v_ref_base")


def history_fields(layer: str) -> tuple[ObsField, ...]:
    """The fields of ``layer``'s frame an ``obs_history`` step holds, in order."""
    return tuple(f for f in fields(layer) if f.name in HISTORY_FIELDS)


def history_index(layer: str) -> np.ndarray:
    """Their entries in a frame (int64 indexes), the layout of one history step."""
    return np.array([i for f in history_fields(layer) for i in range(f.offset, f.offset + f.size)],
                    dtype=np.int64)


def obs_dim(layer: str, obs_history: int = 0, obstacle_obs: int = 0, lidar_rays: int = 0) -> int:
    """Entries per robot of ``layer``'s observation with ``obs_history`` past steps and the
    obstacle block of :func:`extra_fields` (none when both counts are 0)."""
    extra = sum(f.size for f in extra_fields(layer, obstacle_obs, lidar_rays))
    return frame_dim(layer) + extra + obs_history * history_index(layer).size


#: The K nearest obstacles and the lidar rays observed by default (``obstacle_obs=None``,
#: ``lidar_rays=None``): 4 and 16 at the layers that steer the formation around obstacles
#: (planning, control), none at the others (their observation is as before: the on-line
#: planner, if any, does the avoiding). The lidar because a wall's nearest point says where
#: the wall is, not where its opening is.
DEFAULT_OBSTACLE_OBS = {"planning": 4, "control": 4}
DEFAULT_LIDAR_RAYS = {"planning": 16, "control": 16}


def extra_fields(layer: str, obstacle_obs: int, lidar_rays: int) -> tuple[ObsField, ...]:
    """The obstacle block after ``layer``'s fields (empty when obstacle_obs = lidar_rays = 0):
    the formation's centroid error in the path frame, the on-line planner's change, then
    per robot its K = obstacle_obs nearest obstacles and lidar_rays ranges, from its
    measured pose (its frame: x forward, y left). Distances scaled by the formation's size
    max(pFd, qFd) (so a policy sees the obstacles relative to the formation it steers); the
    lidar by its range."""
    if not obstacle_obs and not lidar_rays:
        return ()
    k = frame_dim(layer)
    rows = [("path_error", 2, "centroid error q_des - q [along the path, left of it]", "m"),
            ("planner_change", 2, "the references' change: lateral offset o / offset_max, blend l", "-"),
            ("obstacles", 4 * obstacle_obs, "K nearest obstacles, nearest first: closest point [x, y] in the "
             "robot's frame, distance, mask (1: a slot holds one)", "/ max(pFd, qFd), mask -"),
            ("lidar", lidar_rays, "ranges along psi + 2 pi j / L (ReactivePlanner's lidar_range cap)",
             "/ lidar_range")]
    out = []
    for name, size, quantity, scaling in rows:
        if size:
            out.append(ObsField(name, k, size, "extra", quantity, scaling, name != "lidar"))
            k += size
    return tuple(out)
