"""Where the agent acts: the action layers, one registry (:data:`ACTION_LAYERS`).

Per robot, a normalised action a in [-1, 1]^2 becomes the robot layer's input v_ref:

* ``velocity``: v_ref = a * ref_max (ref_max = [u_max th4, w_max th6] per robot, ~[0.75 m/s,
  1.88 rad/s] for the Pioneer); the agent replaces every layer above the robots.
* ``compensation``: same mapping; the control layer runs and the agent replaces the
  compensation layer (it observes v_d, v_d_dot, v and the velocity error).
* ``residual``: v_ref = v_ref_base + a * residual_scale, v_ref_base from a compensator
  under the residual (``residual_base``, adaptive by default); a = 0 gives it exactly.
* ``planning``: the agent is the on-line planning layer: the mean over the robots of
  a[0] * offset_max and clip(a[1], 0, 1) are the targets of the references' lateral offset
  [m] and shape blend (to the column), followed rate- and acceleration-limited as the
  reactive planner's (:mod:`formation_env.online`); the control layer, J^-1, K_r^-1 and
  the compensator (``residual_base``) run beneath: a = 0 gives the off-line plan with the
  paper's controller.
* ``control``: the agent is the control layer: each robot's a * CONTROL_POINT_SPEED
  (0.5 m/s) is its point of interest's desired velocity in its own frame [forward, left];
  K_r^-1 (eq. 2: u = forward, w = left / a) makes it v_d, and the compensator
  (``residual_base``) v_ref, in the same step.

v_ref is then clipped to +-ref_max (the servo accepts no more).
"""

from __future__ import annotations

from dataclasses import dataclass

from formation_env.envs import constants
from formation_env.registry import Registry

__all__ = ["ACTION_LAYERS", "ActionLayer"]


@dataclass(frozen=True)
class ActionLayer:
    """One action layer: its name, its code in the compiled step, what runs under it."""

    name: str
    #: the compiled step's dispatch code (:mod:`formation_env.envs.constants`)
    code: int
    #: the control layer (eq. 6, J^-1, eq. 2, v_d differencing) runs in the step
    runs_control: bool
    #: a compensator runs under the agent's action (v_ref = base + residual)
    has_base: bool
    summary: str


#: The action layers by name (``action_layer=`` of every face, ``--layer`` of the CLI).
ACTION_LAYERS: Registry[ActionLayer] = Registry("action_layer", [
    ("velocity", ActionLayer("velocity", constants.VELOCITY, False, False,
                             "v_ref = a ref_max: the agent is the whole controller")),
    ("compensation", ActionLayer("compensation", constants.COMPENSATION, True, False,
                                 "v_ref = a ref_max, v_d observed: replaces compensation")),
    ("residual", ActionLayer("residual", constants.RESIDUAL, True, True,
                             "v_ref = base + a residual_scale: a residual on a compensator")),
    ("planning", ActionLayer("planning", constants.PLANNING, True, True,
                             "a sets the references' lateral offset and shape blend: replaces on-line "
                             "planning")),
    ("control", ActionLayer("control", constants.CONTROL, True, True,
                            "a is each robot's desired point velocity: replaces the control layer")),
])
