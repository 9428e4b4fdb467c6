"""Parameter sets of the 5R parallel robot (the paper's Table 1).

Two named sets are provided: :data:`REAL` (the robot as built, used by the plant) and
:data:`IDENTIFIED` (the model the controllers and the estimator believe in). Every value is
in SI units; the names are the FMU parameter names (docs/architecture.md, 'FMU interfaces').
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

#: Names of the geometric parameters (what the estimator needs).
GEOMETRY_NAMES: tuple[str, ...] = ("a1x", "a1y", "a2x", "a2y", "L1", "L2", "l1", "l2")

#: Names of the inertial parameters.
INERTIA_NAMES: tuple[str, ...] = (
    "m_c", "m_L1", "m_L2", "m_l1", "m_l2", "I_L1", "I_L2", "I_l1", "I_l2", "I_c",
)

#: SI unit and description of every parameter (used for the FMU model descriptions).
PARAMETER_INFO: dict[str, tuple[str, str]] = {
    "a1x": ("m", "x of actuated base joint 1"),
    "a1y": ("m", "y of actuated base joint 1"),
    "a2x": ("m", "x of actuated base joint 2"),
    "a2y": ("m", "y of actuated base joint 2"),
    "L1": ("m", "length of proximal link 1"),
    "L2": ("m", "length of proximal link 2"),
    "l1": ("m", "length of distal link 1"),
    "l2": ("m", "length of distal link 2"),
    "m_c": ("kg", "point mass at the TCP"),
    "m_L1": ("kg", "mass of proximal link 1"),
    "m_L2": ("kg", "mass of proximal link 2"),
    "m_l1": ("kg", "mass of distal link 1"),
    "m_l2": ("kg", "mass of distal link 2"),
    "I_L1": ("kg.m2", "inertia of proximal link 1 about its centre of mass"),
    "I_L2": ("kg.m2", "inertia of proximal link 2 about its centre of mass"),
    "I_l1": ("kg.m2", "inertia of distal link 1 about its centre of mass"),
    "I_l2": ("kg.m2", "inertia of distal link 2 about its centre of mass"),
    "I_c": ("kg.m2", "inertia of the end effector, rigidly attached to distal link 1"),
    "g": ("m/s2", "gravitational acceleration along -y (0: horizontal plane)"),
}

#: The parameter checks' messages (every value finite, the lengths positive, the inertias
#: non-negative), ``str.format`` templates shared by every kind of FMU (the native
#: ``ROBOT_MESSAGE_<NAME>`` are generated from them: :mod:`fmus.builder.native_data`).
MESSAGES = {
    "not_finite": "robot parameter {name} must be a finite number, got {value}",
    "not_positive": "robot parameter {name} must be positive, got {value}",
    "negative": "robot parameter {name} must be non-negative, got {value}",
}


@dataclass(frozen=True)
class RobotParameters:
    """Geometry and inertia of a 5R parallel robot.

    Base joints at ``a_i = (a{i}x, a{i}y)``; proximal links of length ``L_i`` with their
    centre of mass at mid-link; distal links of length ``l_i`` likewise; a point mass
    ``m_c`` at the TCP; the end-effector inertia ``I_c`` rides on distal link 1. Gravity
    ``g`` acts along -y.

    Parameters
    ----------
    a1x, a1y, a2x, a2y : float
        Base joints [m].
    L1, L2, l1, l2 : float
        Proximal and distal link lengths [m], positive.
    m_c, m_L1, m_L2, m_l1, m_l2 : float
        TCP point mass and link masses [kg], non-negative.
    I_L1, I_L2, I_l1, I_l2, I_c : float
        Link inertias about their centres of mass and the end-effector inertia [kg.m2],
        non-negative.
    g : float
        Gravitational acceleration along -y [m/s2] (0: horizontal plane).

    Raises
    ------
    ValueError
        If a value is not a finite number or out of its range.
    """

    a1x: float
    a1y: float
    a2x: float
    a2y: float
    L1: float
    L2: float
    l1: float
    l2: float
    m_c: float
    m_L1: float
    m_L2: float
    m_l1: float
    m_l2: float
    I_L1: float
    I_L2: float
    I_l1: float
    I_l2: float
    I_c: float
    g: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or value != value or abs(value) == float("inf"):
                raise ValueError(MESSAGES["not_finite"].format(name=f.name, value=repr(value)))
        for name in ("L1", "L2", "l1", "l2"):
            if getattr(self, name) <= 0.0:
                raise ValueError(MESSAGES["not_positive"].format(name=name, value=getattr(self, name)))
        for name in INERTIA_NAMES:
            if getattr(self, name) < 0.0:
                raise ValueError(MESSAGES["negative"].format(name=name, value=getattr(self, name)))

    def with_values(self, **values: float) -> RobotParameters:
        """Return a copy with some values replaced.

        Parameters
        ----------
        **values : float
            New values by parameter name.

        Returns
        -------
        RobotParameters
            The copy (validated).

        Raises
        ------
        TypeError
            For an unknown name.
        """
        return replace(self, **values)

    def as_dict(self) -> dict[str, float]:
        """All parameters by FMU name.

        Returns
        -------
        dict of str to float
            Name to value, in field order.
        """
        return asdict(self)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> RobotParameters:
        """Build from a mapping that holds every parameter name (extra keys are ignored).

        Parameters
        ----------
        values : mapping of str to number
            Every parameter but ``g`` (default 0) must be there.

        Returns
        -------
        RobotParameters
            The parameter set.

        Raises
        ------
        ValueError
            Naming the missing parameters, or a value out of range.
        """
        names = [f.name for f in fields(cls)]
        missing = [n for n in names if n not in values and n != "g"]
        if missing:
            raise ValueError(f"robot parameters missing: {', '.join(missing)}")
        return cls(**{n: float(values[n]) for n in names if n in values})


#: The real robot (Table 1, "Real Value").
REAL = RobotParameters(
    a1x=-0.5, a1y=0.0, a2x=0.5, a2y=0.0,
    L1=0.5, L2=0.5, l1=1.0, l2=1.0,
    m_c=0.5, m_L1=0.4239, m_L2=0.4239, m_l1=0.8477, m_l2=0.8477,
    I_L1=8.800e-3, I_L2=8.800e-3, I_l1=7.070e-2, I_l2=7.070e-2, I_c=8.3333e-4,
)

#: The identified model used by the estimator and the controllers (Table 1, "Identified Value").
IDENTIFIED = RobotParameters(
    a1x=-0.4950, a1y=-0.005, a2x=0.4950, a2y=-0.005,
    L1=0.495, L2=0.495, l1=0.995, l2=0.995,
    m_c=0.6, m_L1=0.3239, m_L2=0.4239, m_l1=0.7477, m_l2=0.7477,
    I_L1=8.800e-3, I_L2=8.800e-3, I_l1=7.770e-2, I_l2=7.770e-2, I_c=8.3333e-4,
)
