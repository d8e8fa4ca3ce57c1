"""What the env's numpy side and its compiled step share (plain Python data: both import
this, neither imports the other for it)."""

#: The action layers' codes in the compiled step (formation_env.envs.action_layers holds
#: their names and meaning; the step dispatches on these integers: function arguments
#: would defeat numba's cache).
VELOCITY, COMPENSATION, RESIDUAL, PLANNING, CONTROL = 0, 1, 2, 3, 4
#: [m/s] the control layer's point velocity at |a| = 1 (per axis, in the robot's frame)
CONTROL_POINT_SPEED = 0.5

# ---------------------------------------------------------------------- observation layout
#: The per-robot observation, in order: (field, size, which action layers have it, quantity,
#: scaling, clipped to +-OBS_CLIP). "all": every layer; "control": the layers that run the
#: control layer (ActionLayer.runs_control); "base": those with a compensator under the
#: action (ActionLayer.has_base, which run the control layer too). Fields of fewer layers
#: come last, so a field's offset is the same in every layer that has it.
#: formation_env.envs.observation turns this into the public description (offsets,
#: dimensions, the docstring table); the compiled step writes at the OBS_* offsets below;
#: tests/test_observation.py pins every index.
_ALL, _CONTROL, _BASE = "all", "control", "base"
OBS_FIELDS = (
    ("q_err", 6, _ALL, "formation error q_des - q = [xF, yF, psiF, pF, qF, betaF]",
     "/ [1 m, 1 m, pi, 1 m, 1 m, pi]", True),
    ("q_des_dot", 6, _ALL, "desired formation velocity q_des_dot",
     "/ [0.5 m/s, 0.5 m/s, 1 rad/s, 0.5, 0.5, 1]", True),
    ("own_error", 2, _ALL, "own desired position minus own position, in the robot's frame", "m", True),
    ("path_heading", 2, _ALL, "sin, cos of (path heading - own heading)", "-", False),
    ("velocity", 2, _ALL, "own measured velocity [u, w]", "/ [u_max, w_max]", True),
    ("robot_id", 3, _ALL, "one-hot robot index", "-", False),
    ("prev_action", 2, _ALL, "own previous action", "-", False),
    ("v_d", 2, _CONTROL, "v_d, the control layer's desired velocity (compensation, residual)",
     "/ [u_max, w_max]", True),
    ("v_d_dot", 2, _CONTROL, "v_d_dot (backward difference)", "/ [0.3 m/s^2, 1.745 rad/s^2]", True),
    ("v_err", 2, _CONTROL, "velocity error v_d - v", "/ [u_max, w_max]", True),
    ("v_ref_base", 2, _BASE, "baseline compensator's v_ref (residual only)", "/ ref_max", True),
)
#: observation entries are clipped to +- this (those marked clipped)
OBS_CLIP = 10.0
#: the constant scales of the formation fields (the others are the robot's limits)
OBS_Q_ERR_SCALE = (1.0, 1.0, 3.141592653589793, 1.0, 1.0, 3.141592653589793)  # [m, m, rad, m, m, rad]
OBS_Q_DES_DOT_SCALE = (0.5, 0.5, 1.0, 0.5, 0.5, 1.0)  # [m/s, m/s, rad/s, m/s, m/s, rad/s]


def _offsets() -> dict[str, int]:
    offsets, k = {}, 0
    for name, size, *_ in OBS_FIELDS:
        offsets[name] = k
        k += size
    return offsets


OBS_OFFSET = _offsets()
#: each field's first index (module-level ints: compile-time constants in the kernels)
OBS_Q_ERR, OBS_Q_DES_DOT = OBS_OFFSET["q_err"], OBS_OFFSET["q_des_dot"]
OBS_OWN_ERROR, OBS_PATH_HEADING = OBS_OFFSET["own_error"], OBS_OFFSET["path_heading"]
OBS_VELOCITY, OBS_ROBOT_ID = OBS_OFFSET["velocity"], OBS_OFFSET["robot_id"]
OBS_PREV_ACTION = OBS_OFFSET["prev_action"]
OBS_V_D, OBS_V_D_DOT, OBS_V_ERR = OBS_OFFSET["v_d"], OBS_OFFSET["v_d_dot"], OBS_OFFSET["v_err"]
OBS_V_REF_BASE = OBS_OFFSET["v_ref_base"]
