"""The paper's reproduction (Table I, Fig. 3) and its multi-layer controller as a baseline
policy, built from the layers in :mod:`formation_env` (control, compensation)."""

from formation_env import _aliases

#: the layers the env runs moved into formation_env (0.2); their old paths keep importing
_aliases.install({
    "baselines.compensation": "formation_env.compensation.compensators",
    "baselines.control_layer": "formation_env.control.law",
    "baselines.multilayer": "formation_env.control.multilayer",
})
