"""Robot layer parameters: identified dynamic-model presets and actuator limits.

The velocity-input dynamic model (paper eq. 8, Martins' form) is

    du/dt = (th3/th1) w^2 - (th4/th1) u + u_ref/th1
    dw/dt = -(th5/th2) u w - (th6/th2) w + w_ref/th2

with units th1 [s], th2 [s], th3 [s m / rad^2], th4 [-], th5 [s / m], th6 [-].
The presets below are the published identified sets as shipped in F. N. Martins'
MathWorks File Exchange package 44850 ("velocity-based dynamic model and adaptive
controller for differential steered mobile robot"), which cites Martins et al.,
Control Engineering Practice 16 (2008) 1354-1363; Martins' 2009 PhD thesis (UFES);
De La Cruz & Carelli, Robotica 2008; Laut 2011; Shojaei et al. 2011.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from formation_env.errors import ConfigError
from formation_env.geometry import NUM_ROBOTS
from formation_env.validation import as_finite_array, require_positive_fields

__all__ = [
    "PRESETS",
    "PRESET_SOURCES",
    "ActuatorLimits",
    "RobotParams",
    "preset_theta",
]

_MARTINS = "Martins, File Exchange 44850 (Martins et al. CEP 2008; Martins PhD 2009)"

#: Identified theta = [th1..th6] per named robot.
PRESETS: MappingProxyType[str, tuple[float, ...]] = MappingProxyType(
    {
        "pioneer3dx_laser": (0.2604, 0.2509, -0.000499, 0.9965, 0.00263, 1.0768),
        "pioneer3dx": (0.5338, 0.2168, -0.0134, 0.9560, -0.0843, 1.0590),
        "pioneer3dx_laut": (0.2183, 0.1918, -0.0050, 0.9993, -0.0279, 1.0142),
        "pioneer2": (0.1992, 0.13736, 0.001954, 0.9907, 0.01554, 0.9866),
        "pioneer2_computer": (0.3037, 0.2768, -0.0004018, 0.9835, 0.003818, 1.0725),
        "wheelchair_55kg": (0.3759, 0.0188, 0.0128, 1.0027, -0.0015, 0.9808),
        "wheelchair_125kg": (0.4263, 0.0289, 0.0058, 0.9883, 0.0134, 0.9931),
        "khepera3": (0.0228, 0.0568, -0.0001, 1.0030, 0.0732, 0.9981),
        "robulab10": (6.06, 0.284, 0.54, 6.48, 1.26, 1.8),
    }
)

#: Where each preset comes from.
PRESET_SOURCES: MappingProxyType[str, str] = MappingProxyType(
    {
        "pioneer3dx_laser": f"Pioneer 3-DX with SICK laser, package default; {_MARTINS}",
        "pioneer3dx": f"Pioneer 3-DX without laser; {_MARTINS}",
        "pioneer3dx_laut": "Pioneer 3-DX; Laut 2011, via File Exchange 44850",
        "pioneer2": f"Pioneer 2 without on-board computer; {_MARTINS}",
        "pioneer2_computer": f"Pioneer 2 with on-board computer; {_MARTINS}",
        "wheelchair_55kg": "Robotic wheelchair + 55 kg person; De La Cruz & Carelli 2008",
        "wheelchair_125kg": "Robotic wheelchair + 125 kg person; De La Cruz & Carelli 2008",
        "khepera3": "Khepera III; Laut 2011, via File Exchange 44850",
        "robulab10": "RobuLAB-10; Shojaei et al. 2011, via File Exchange 44850",
    }
)


def preset_theta(name: str) -> np.ndarray:
    """Return the identified theta (6,) of a named preset (see :data:`PRESETS`)."""
    try:
        return np.array(PRESETS[name], dtype=np.float64)
    except KeyError:
        raise ConfigError(
            f"unknown robot preset {name!r}; known presets: {', '.join(sorted(PRESETS))}"
        ) from None


@dataclass(frozen=True)
class ActuatorLimits:
    """Saturations of the robot layer (defaults: the Pioneer plant block of package 44850).

    Attributes:
        u_max: |u| limit [m/s].
        w_max: |w| limit [rad/s].
        du_max: |du/dt| limit [m/s^2].
        dw_max: |dw/dt| limit [rad/s^2].
    Any limit may be ``inf`` to switch it off.
    """

    u_max: float = 0.75
    w_max: float = 1.745
    du_max: float = 0.3
    dw_max: float = 1.745

    def __post_init__(self) -> None:
        require_positive_fields(self, ("u_max", "w_max", "du_max", "dw_max"))

    @classmethod
    def none(cls) -> ActuatorLimits:
        """No saturation at all (the ideal model of eq. 8)."""
        inf = float("inf")
        return cls(inf, inf, inf, inf)

    def velocity_array(self) -> np.ndarray:
        """[u_max, w_max] as a (2,) array."""
        return np.array([self.u_max, self.w_max])

    def acceleration_array(self) -> np.ndarray:
        """[du_max, dw_max] as a (2,) array."""
        return np.array([self.du_max, self.dw_max])


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the R robots of one formation (heterogeneous allowed; by
    default R = 3, the paper's triangle, :data:`formation_env.geometry.NUM_ROBOTS`).

    Attributes:
        theta: (R, 6) identified parameters of eq. 8, one row per robot (units above), R >= 1;
            a (6,) row is shared by len(a) robots (a 1-D a of several offsets), else by 3.
        a: (R,) distance from the point of interest to the wheel-axle centre [m], > 0 (eq. 1);
            a scalar is shared by the R robots. The default is 3 offsets of 0.2 m.
        limits: actuator saturations shared by the robots.
    """

    theta: np.ndarray = field(default_factory=lambda: np.tile(preset_theta("pioneer3dx_laser"),
                                                              (NUM_ROBOTS, 1)))
    a: np.ndarray = field(default_factory=lambda: np.full(NUM_ROBOTS, 0.2))
    limits: ActuatorLimits = field(default_factory=ActuatorLimits)

    def __post_init__(self) -> None:
        if not isinstance(self.limits, ActuatorLimits):
            raise ConfigError(f"limits must be an ActuatorLimits, got {type(self.limits).__name__}")
        theta = as_finite_array(self.theta, "theta")
        a = as_finite_array(self.a, "a")
        if theta.shape == (6,):  # one row for every robot: as many as a has offsets, else 3
            theta = np.tile(theta, (a.shape[0] if a.ndim == 1 and a.shape[0] > 1 else NUM_ROBOTS, 1))
        if theta.ndim != 2 or theta.shape[0] < 1 or theta.shape[1] != 6:
            raise ConfigError(f"theta must have shape (6,) or (R, 6) with R >= 1 robots, got {theta.shape}")
        validate_theta(theta)
        robots = theta.shape[0]
        a = np.broadcast_to(a, (robots,)).copy() if a.shape in ((), (1,)) else a
        if a.shape != (robots,):
            raise ConfigError(f"a must be a scalar or have shape ({robots},) (one offset per robot of "
                              f"theta; the default a is for 3 robots), got {a.shape}")
        if np.any(a <= 0):
            raise ConfigError(f"a (point-of-interest offset) must be > 0 for every robot, got {a}")
        theta.setflags(write=False)
        a.setflags(write=False)
        object.__setattr__(self, "theta", theta)
        object.__setattr__(self, "a", a)

    @property
    def num_robots(self) -> int:
        """R, the robots of the formation (theta's rows)."""
        return self.theta.shape[0]

    @property
    def ref_max(self) -> np.ndarray:
        """(R, 2) largest references [u_ref, w_ref] each robot's servo accepts: the ones that
        hold the top speeds in steady state, [u_max th4, w_max th6] (eq. 8 at rest with the
        other velocity 0). For the Pioneers th4, th6 ~= 1, so about [0.75 m/s, 1.8 rad/s];
        for a robot whose references are not in velocity units (RobuLAB-10, th4 = 6.48) the
        range scales with it."""
        gain = np.abs(self.theta[:, [3, 5]])
        gain = np.where(gain > 0, gain, 1.0)  # a zero th4/th6 would accept no reference at all
        return np.array([self.limits.u_max, self.limits.w_max]) * gain

    @classmethod
    def from_presets(
        cls,
        names: str | tuple[str, ...] = "pioneer3dx_laser",
        a: float | tuple[float, ...] = 0.2,
        limits: ActuatorLimits | None = None,
        num_robots: int | None = None,
    ) -> RobotParams:
        """Build from one preset name (``num_robots`` robots alike, default 3: the paper's
        triangle) or one name per robot (a heterogeneous formation of len(names) robots)."""
        if num_robots is not None and (isinstance(num_robots, bool) or not isinstance(num_robots, int)
                                       or num_robots < 1):
            raise ConfigError(f"num_robots must be an int >= 1, got {num_robots!r}")
        if isinstance(names, str):
            names = (names,) * (NUM_ROBOTS if num_robots is None else num_robots)
        names = tuple(names)
        if not names or (num_robots is not None and len(names) != num_robots):
            raise ConfigError(f"need one preset name or one per robot ({num_robots or 'R >= 1'}), "
                              f"got {len(names)}")
        theta = np.stack([preset_theta(n) for n in names])
        return cls(theta=theta, a=np.asarray(a, dtype=float), limits=limits or ActuatorLimits())


def validate_theta(theta: np.ndarray) -> None:
    """Raise ConfigError unless th1 > 0 and th2 > 0 (H positive definite, eq. 8 property 1).

    Args:
        theta: (..., 6) parameter array.
    """
    if np.any(theta[..., 0] <= 0) or np.any(theta[..., 1] <= 0):
        raise ConfigError(
            "theta1 and theta2 (inertia terms of H, eq. 8) must be > 0; got "
            f"theta1 min {np.min(theta[..., 0])!r}, theta2 min {np.min(theta[..., 1])!r}"
        )
