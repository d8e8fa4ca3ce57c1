"""What the env's numpy side and its compiled step share (plain Python data: both import
this, neither imports the other for it)."""

#: The action layers' codes in the compiled step (formation_env.envs.action_layers holds
#: their names and meaning; the step dispatches on these integers: function arguments
#: would defeat numba's cache).
VELOCITY, COMPENSATION, RESIDUAL = 0, 1, 2
