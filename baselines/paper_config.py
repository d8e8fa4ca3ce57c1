"""Every value the reproduction of the paper's Section V needs, with where it comes from.

The paper fixes the trajectory, the shape schedule, the robot family ("the Pioneer"), the
three simulations (no compensation; compensation from 40 % wrong estimates without update;
the same with update) and that kappa was tuned with compensation off and then kept. It does
not publish kappa, the compensator gains, gamma, Gamma, the initial poses, the sign of the
40 % error, the simulation length or the exact IAE/ITAE formula. The choices below fill those
gaps; ``formation-env reproduce --sweep`` shows how much the result depends on them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["PAPER_TABLE_I", "PaperSettings"]

#: Table I of the paper: IAE and ITAE of the pose P_F and the shape S_F.
PAPER_TABLE_I = {
    "none": {"IAE_P": 37.2, "IAE_S": 28.6, "ITAE_P": 1077.7, "ITAE_S": 701.1},
    "fixed": {"IAE_P": 18.0, "IAE_S": 13.5, "ITAE_P": 540.6, "ITAE_S": 310.7},
    "adaptive": {"IAE_P": 16.8, "IAE_S": 13.3, "ITAE_P": 476.9, "ITAE_S": 302.0},
}


@dataclass(frozen=True)
class PaperSettings:
    """The reproduction's configuration (one place; serialised into the JSON output).

    Each field's comment says whether it is the paper's value (paper), a published
    value from elsewhere (source named), or our choice (choice, with the reason).
    """

    # paper, Section V: 60 s (14 s < t < 46 s shape change, then "final" shape); Ts: the
    # Pioneer's 100 ms control cycle (Martins' package).
    duration: float = 60.0
    dt: float = 0.1
    # choice: RK4 substeps per Ts (converged to < 1e-6 m at 4; see tests/test_dynamics.py).
    substeps: int = 4
    # paper: "the model of the robot Pioneer"; the identified set of Martins' package
    # default (Pioneer 3-DX with SICK laser), a = 0.2 m and its plant-block limits.
    robot: str = "pioneer3dx_laser"
    a: float = 0.2
    actuator_limits: bool = True
    # paper: a step between shapes (transition 0 s).
    shape_transition: float = 0.0
    # choice: kappa, one gain for all six variables, tuned as the paper says (compensation
    # off: higher values oscillate, lower lag) by `formation-env reproduce --tune`: the
    # minimum of IAE_P + IAE_S for the no-compensation run over kappa = 0.1 .. 3.0 (step
    # 0.1) is 1.3; from 1.7 on the loop oscillates (IAE x10): "higher values increase
    # oscillations, lower values cause a delay", as the paper says.
    kappa: tuple[float, ...] = (1.3, 1.3, 1.3, 1.3, 1.3, 1.3)
    # source: Martins' package 44850 adaptive example (the paper gives none).
    k_u: float = 4.0
    k_w: float = 4.0
    l_u: float = 1.0
    l_w: float = 1.0
    gamma: tuple[float, ...] = (1.7, 1.1, 0.5, 0.3, 0.01, 0.5)
    # source: same package: its leakage gamma*Gamma; Gamma = leakage / gamma.
    leakage: tuple[float, ...] = (0.0005, 0.001, 0.001, 0.00006, 0.001, 0.001)
    # paper: "an error of 40 %"; choice: the sign, theta^0 = (1 + e) theta. -0.4 under-
    # estimates every parameter (Martins' package starts from theta / 1.5, also below).
    estimate_error: float = -0.4
    # choice: initial formation: the desired one at t = 0 moved by (dx, dy) [m], rotated by
    # dpsi [rad], robots at rest heading along +x (the path's initial direction). Zero: the
    # paper reports 0.1 <= u <= 0.7 m/s and |w| <= 1 rad/s, i.e. no large initial transient;
    # a (-0.5, -0.5) m offset saturates the actuators at the start (see README, sweep).
    initial_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # choice: v_d_dot = backward difference clipped to the actuator acceleration limits.
    clip_vd_dot: bool = True
    # choice: IAE = sum_k Ts ||e_k||, ITAE = sum_k t_k Ts ||e_k|| with the Euclidean norm of
    # the 3-vector error (P: m, m, rad; S: m, m, rad), as the group's later formation code.
    metric: str = "norm"

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def Gamma(self) -> np.ndarray:
        return np.asarray(self.leakage) / np.asarray(self.gamma)
