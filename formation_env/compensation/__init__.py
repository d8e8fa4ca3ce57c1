"""Dynamic compensation layer (Section IV, eqs. 9-10): the :class:`Compensator` interface and
the paper's three: none, fixed (eq. 9), adaptive (eqs. 9-10).

- :mod:`~formation_env.compensation.compensators`: the interface and the three compensators;
- :mod:`~formation_env.compensation.kernels`: their compiled implementation (numba).
"""

from formation_env.compensation.compensators import (
    COMPENSATORS,
    AdaptiveCompensation,
    Compensator,
    CompensatorGains,
    FixedCompensation,
    NoCompensation,
    make_compensator,
    regressor,
)

__all__ = ["COMPENSATORS", "AdaptiveCompensation", "Compensator", "CompensatorGains", "FixedCompensation",
           "NoCompensation", "make_compensator", "regressor"]
