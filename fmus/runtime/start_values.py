"""The value every connected input has at the start of the shipped system: the FMUs' start values.

An importer that runs one FMU alone with nothing set feeds it its inputs' start values, and a
master without an initial exchange starts the connected inputs at them. Both must see the
loop at rest at its start, so every input starts at the value the block feeding it
publishes at ``t = 0`` in the shipped system:

- ``Plant5R``'s torques at 0 (the controllers publish 0 before their first sample);
- ``TcpEstimator``'s joint angles and rates: the real robot at rest at the plant's default
  pose :data:`REST_POSE` (its inverse kinematics; the rates 0);
- each controller's estimate: the identified geometry's forward kinematics of those angles
  (the estimator's output at ``t = 0``; not :data:`REST_POSE` itself, by the identification's
  bias), its preview the ``Reference`` FMU's default preview at ``t = 0`` and
  ``fault_time = -1`` (no fault).

The values follow from the design the FMU embeds (its ``real`` and ``identified`` robots),
so a changed robot gets its own start values.
"""

from __future__ import annotations

from dataclasses import dataclass

from .estimator import TcpStateEstimator
from .plant import RobotPlant
from .reference import SinusoidalReference
from .robot import RobotParameters

#: The plant's default initial TCP position [m] (``x0``, ``y0``): the workspace centre, at rest.
REST_POSE = (0.0, 0.95)
#: The ``Reference`` FMU's default time between preview samples [s] (the 10 ms sample period).
DEFAULT_PREVIEW_STEP = 0.01


@dataclass(frozen=True)
class SystemStart:
    """The outputs of the shipped system's blocks at ``t = 0`` (the inputs' start values).

    Attributes
    ----------
    joints : tuple of float
        The plant's ``(q1, q2, dq1, dq2)`` [rad, rad/s].
    estimate : tuple of float
        The estimator's ``(x_hat, y_hat, vx_hat, vy_hat)`` [m, m/s].
    preview : tuple of float
        The reference's preview, in the order of :func:`~fmus.runtime.reference.preview_names`.
    """

    joints: tuple[float, float, float, float]
    estimate: tuple[float, float, float, float]
    preview: tuple[float, ...]


def system_start(real: RobotParameters, identified: RobotParameters,
                 reference: SinusoidalReference | None = None) -> SystemStart:
    """The loop at rest at :data:`REST_POSE` with the default reference, at ``t = 0``.

    Parameters
    ----------
    real : RobotParameters
        The real robot (the plant's parameters).
    identified : RobotParameters
        The identified robot (the estimator's geometry).
    reference : SinusoidalReference, optional
        The reference; the ``Reference`` FMU's defaults without.

    Returns
    -------
    SystemStart
        The joint measurements, the estimate and the preview at ``t = 0``.

    Raises
    ------
    KinematicsError
        If the rest pose is out of the real robot's reach, or its angles give no pose in
        the identified geometry.
    """
    joints = RobotPlant(real, *REST_POSE).joint_measurements()
    estimate = TcpStateEstimator(identified).estimate(*joints)
    preview = (reference or SinusoidalReference()).preview(0.0, DEFAULT_PREVIEW_STEP)
    return SystemStart(joints=_unsigned_zeros(joints), estimate=_unsigned_zeros(estimate),
                       preview=_unsigned_zeros(preview))


def _unsigned_zeros(values) -> tuple[float, ...]:
    """The values with ``-0.0`` written as ``0.0`` (a start value of ``-0.0`` reads as a typo)."""
    return tuple(v + 0.0 for v in values)
