"""Simulation: N formations of robots integrated together, episode randomisation, and the
counter-based random numbers (bit-identical whatever the batch size).

- :mod:`~formation_env.sim.simulator`: :class:`BatchSimulator`, :class:`Randomization`;
- :mod:`~formation_env.sim.rng`: the counter-based generator and seeding rules;
- :mod:`~formation_env.sim.constants`: stream numbers and draw layouts both sides share;
- :mod:`~formation_env.sim.kernels`: the compiled hash, normals and episode starts (numba, lazy).
"""

from formation_env.sim.constants import NOISE_METHODS, PAYLOAD_THETA_INDICES
from formation_env.sim.simulator import BatchSimulator, Randomization

__all__ = ["NOISE_METHODS", "PAYLOAD_THETA_INDICES", "BatchSimulator", "Randomization"]
