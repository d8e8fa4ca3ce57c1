"""The paper's multi-layer controller as a policy on the RL environments.

It acts at the ``velocity`` action layer: it reads the measured state the env exposes
(``core.signals``: the same float64 measurements the observations are made from), runs
planning -> control layer -> conversion -> compensation, and returns normalised actions
a = v_ref / ref_max. Through ``parallel_env(action_layer="velocity")`` it produces
the trajectory of ``formation-env reproduce`` (tests/test_envs.py checks it).
"""

from __future__ import annotations

import numpy as np

from baselines.paper_config import PaperSettings
from baselines.reproduce import paper_compensator
from formation_env.compensation import Compensator
from formation_env.control.multilayer import MultiLayerController

__all__ = ["BaselinePolicy"]


class BaselinePolicy:
    """Multi-layer controller (none / fixed / adaptive compensation) for an env's core.

    Args:
        core: the env's :class:`formation_env.envs.core.FormationCore` (``env.core`` or
            ``env.unwrapped.core``); its plan and robots are used.
        method: "none", "fixed" or "adaptive" (estimates: ``settings.estimate_error``), or
            any :class:`~formation_env.compensation.Compensator` instance, run as it is
            through its ``__call__`` (numpy: a compensator of your own needs no compiled
            form here, unlike the env's ``residual_base``).
        settings: gains and estimate error (default: the reproduction's).
    """

    def __init__(self, core, method: str | Compensator = "adaptive",
                 settings: PaperSettings | None = None) -> None:
        s = settings or PaperSettings()
        self.core = core
        comp = method if isinstance(method, Compensator) else paper_compensator(method, s, core.robot.theta)
        self.controller = MultiLayerController.for_robot(core._plan_at, s.kappa, comp, core.robot, core.dt,
                                                         s.clip_vd_dot)
        self.method = comp.name if isinstance(method, Compensator) else method

    def reset(self, indices: np.ndarray | None = None) -> None:
        """Call after the env's reset (all formations, or those in ``indices``)."""
        self.controller.reset(self.core.n, indices)

    def actions(self) -> np.ndarray:
        """(N, R, 2) normalised actions for the core's current measurements."""
        s = self.core.signals
        v_ref = self.controller(s["t"], s["pose"], s["velocity"])
        return v_ref / self.core.ref_max

    def parallel_actions(self) -> dict[str, np.ndarray]:
        """Actions as the PettingZoo dict for an N = 1 env."""
        a = self.actions()[0]
        return {f"robot_{i}": row for i, row in enumerate(a)}
