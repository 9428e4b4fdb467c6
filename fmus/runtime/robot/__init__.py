"""The shared 5R robot model: parameter sets, kinematics and task-space dynamics.

Plain importable code with relative imports only, so the FMU builder can embed it in each
FMU under a unique package name.
"""

from .dynamics import (
                       dynamics_matrices,
                       forward_dynamics,
                       generalized_terms,
                       inverse_dynamics,
                       kinetic_energy,
                       potential_energy,
                       task_space_dynamics,
)
from .kinematics import (
                       ELBOWS_OUT,
                       TCP_UP,
                       KinematicsError,
                       chain_terms,
                       elbow_positions,
                       forward_kinematics,
                       ik_jacobian,
                       inverse_kinematics,
                       joint_rates,
                       singularity_margins,
                       tcp_velocity,
)
from .parameters import GEOMETRY_NAMES, IDENTIFIED, INERTIA_NAMES, PARAMETER_INFO, REAL, RobotParameters

__all__ = [
    "ELBOWS_OUT", "TCP_UP", "GEOMETRY_NAMES", "INERTIA_NAMES", "PARAMETER_INFO", "IDENTIFIED", "REAL",
    "KinematicsError", "RobotParameters", "chain_terms", "dynamics_matrices", "elbow_positions",
    "forward_dynamics", "forward_kinematics", "generalized_terms", "ik_jacobian", "inverse_dynamics",
    "inverse_kinematics", "joint_rates", "kinetic_energy", "potential_energy", "singularity_margins",
    "task_space_dynamics", "tcp_velocity",
]
