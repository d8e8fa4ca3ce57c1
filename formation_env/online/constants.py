"""Codes and fixed sizes the on-line planning layer's numpy side and its compiled kernels
share (plain numbers: both sides import this, neither imports the other for it)."""

#: StepConfig.online / World.planner: what changes the references inside the step.
#: NO_PLANNER: nothing (``none``, and ``scheduled``, whose timed shape change is written
#: into the plan at reset); REACTIVE: the rule-based planner of
#: :func:`formation_env.online.kernels.reactive_plan` runs every step.
NO_PLANNER, REACTIVE = 0, 1
#: The ``planning`` action layer: the agent's actions are the targets (the mean over the
#: three robots of a[0] * offset_max and clip(a[1], 0, 1)), followed as the reactive
#: planner's are.
AGENT = 2
#: World.state columns: lateral offset o [m] of the desired centroid (left of the path
#: positive), blend l in [0, 1] from the plan's shape to the column, and their rates
#: [m/s, 1/s] (the step adds them to q_des_dot: the control layer uses the derivatives).
STATE_OFFSET, STATE_BLEND, STATE_OFFSET_RATE, STATE_BLEND_RATE = 0, 1, 2, 3
STATE_SIZE = 4
#: Candidate blends the reactive planner tries: l = k / (BLENDS - 1), k = 0..BLENDS - 1.
BLENDS = 4
#: Most lateral offsets it tries (2 offset_max / offset_step + 1 must not exceed this).
MAX_OFFSETS = 41
#: Most time samples of its horizon (behind + now + ahead).
MAX_SAMPLES = 32
