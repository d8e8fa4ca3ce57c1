"""Constants the simulator's numpy side and its compiled kernels share (no numpy, no numba:
both sides import this, neither imports the other for it)."""

STREAM_RESET = 1  #: randomisation drawn at reset (theta scaling, offsets, events)
STREAM_NOISE = 2  #: sensor noise drawn every step
STREAM_OFFSET = 3  #: initial pose offsets drawn at reset
STREAM_ROBOTS = 4  #: which of a scenario's robot sets an episode drives (one uniform at reset)

#: How the sensor noise's normals are drawn (both from the same counters, STREAM_NOISE):
#: "box-muller" (the default up to commit 598ff52: its numbers) or "ziggurat" (~6x
#: cheaper: Box-Muller's log1p and cos were the env step's largest cost on the noisy
#: scenarios). Chosen per simulator / env (``noise_method=``). The compiled step's codes
#: are the index + 1 (0: no noise).
NOISE_METHODS = ("box-muller", "ziggurat")
#: The default since issue 12 (throughput where users train: the noisy scenarios);
#: ``noise_method="box-muller"`` gives the numbers of the commits before.
DEFAULT_NOISE_METHOD = "ziggurat"

#: Parameters a payload scales: th1, th2 (mass and inertia), th3 and th5 (proportional to
#: the mass in Martins' derivation of eq. 8); th4, th6 are motor terms and stay put.
PAYLOAD_THETA_INDICES = (0, 1, 2, 4)

#: uniforms of a formation's reset draw per robot: 6 theta factors; then 3 per formation
#: (payload happens, time, factor); normals per robot: x, y, psi offsets
RESET_UNIFORMS_PER_ROBOT, RESET_UNIFORMS_EVENT, RESET_OFFSETS_PER_ROBOT = 6, 3, 3
