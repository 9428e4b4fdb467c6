"""Kinematics of the 5R parallel robot (conventions: docs/architecture.md, 'Conventions').

Base joint ``a_i``, proximal link ``b_i = a_i + L_i (cos q_i, sin q_i)``, distal link from
``b_i`` to the TCP ``c`` with ``|c - b_i| = l_i``. Angles are measured from +x,
counter-clockwise. The functions work on Python floats (they run inside 10 ms control
loops, where numpy's per-call cost on 2-vectors would dominate) and are the single
implementation used by the FMUs, the offline design and the tests.

Velocity relation: differentiating ``|c - b_i|^2 = l_i^2`` gives ``A_x c' = A_q q'`` with
rows ``A_x[i] = r_i^T`` (``r_i = c - b_i``, the distal link vector) and
``A_q = diag(L_i r_i . e_i^perp)``, ``e_i^perp = (-sin q_i, cos q_i)``. The inverse
kinematic Jacobian is ``J = A_q^-1 A_x`` (``q' = J c'``). ``det A_q = 0`` is the serial
(type 1) singularity, ``det A_x = 0`` the parallel (type 2) one.

The functions share their arguments' names and meanings: ``p`` (:class:`RobotParameters`)
is the geometry used (real or identified); ``x, y`` is the TCP position [m] and ``vx, vy``
its velocity [m/s]; ``q1, q2`` are the actuated angles [rad] (of that TCP position, where a
function takes both) and ``dq1, dq2`` the joint rates [rad/s].
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ..errors import FmusError
from .parameters import RobotParameters

#: Working mode "elbows out": q1 = gamma1 + beta1, q2 = gamma2 - beta2.
ELBOWS_OUT: tuple[int, int] = (1, -1)
#: Assembly mode "TCP above the elbows".
TCP_UP: int = 1


class KinematicsError(FmusError, ValueError):
    """A pose that the mechanism cannot reach, or reaches only at a singularity."""


class ChainTerms(NamedTuple):
    """Per-chain kinematic quantities at one pose (chain i = 1, 2)."""

    cos_q: float
    sin_q: float
    rx: float   # distal link vector r_i = c - b_i
    ry: float
    den: float  # L_i * (r_i . e_i^perp), the diagonal entry of A_q


def inverse_kinematics(p: RobotParameters, x: float, y: float,
                       working_mode: tuple[int, int] = ELBOWS_OUT) -> tuple[float, float]:
    """Actuated angles ``(q1, q2)`` [rad] that place the TCP at ``(x, y)``.

    Parameters
    ----------
    p, x, y
        See the module docstring.
    working_mode : (int, int)
        Sign of ``beta_i`` for each chain; ``(1, -1)`` is "elbows out".

    Returns
    -------
    (float, float)
        ``(q1, q2)`` [rad].

    Raises
    ------
    KinematicsError
        If the point is out of reach of either chain.
    """
    q = []
    for (ax, ay, L, l), sign in zip(((p.a1x, p.a1y, p.L1, p.l1), (p.a2x, p.a2y, p.L2, p.l2)),
                                    working_mode):
        dx, dy = x - ax, y - ay
        d = math.hypot(dx, dy)
        if d == 0.0:
            raise KinematicsError(f"TCP ({x:.6g}, {y:.6g}) m coincides with a base joint")
        cos_beta = (d * d + L * L - l * l) / (2.0 * L * d)
        if not -1.0 <= cos_beta <= 1.0:
            raise KinematicsError(
                f"TCP ({x:.6g}, {y:.6g}) m is out of reach (distance {d:.6g} m to a base joint, "
                f"reachable {abs(L - l):.6g}..{L + l:.6g} m)")
        q.append(math.atan2(dy, dx) + sign * math.acos(cos_beta))
    return q[0], q[1]


def elbow_positions(p: RobotParameters, q1: float, q2: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Elbow points ``(b1, b2)``, each ``(x, y)`` [m], for actuated angles ``q1, q2`` [rad]."""
    return ((p.a1x + p.L1 * math.cos(q1), p.a1y + p.L1 * math.sin(q1)),
            (p.a2x + p.L2 * math.cos(q2), p.a2y + p.L2 * math.sin(q2)))


def forward_kinematics(p: RobotParameters, q1: float, q2: float,
                       assembly_mode: int = TCP_UP) -> tuple[float, float]:
    """TCP position ``(x, y)`` [m] for actuated angles ``(q1, q2)``.

    The TCP is the intersection of the circles of radius ``l1`` about ``b1`` and ``l2``
    about ``b2``; ``assembly_mode = +1`` takes the one on the left of ``b1 -> b2``
    (``perp(v) = (-v_y, v_x)``), which is "TCP above the elbows".

    Parameters
    ----------
    p, q1, q2
        See the module docstring.
    assembly_mode : int
        +1 (TCP above the elbows) or -1.

    Returns
    -------
    (float, float)
        ``(x, y)`` [m].

    Raises
    ------
    KinematicsError
        If the distal links cannot close the loop.
    """
    (b1x, b1y), (b2x, b2y) = elbow_positions(p, q1, q2)
    vx, vy = b2x - b1x, b2y - b1y
    d = math.hypot(vx, vy)
    if d == 0.0 or d > p.l1 + p.l2 or d < abs(p.l1 - p.l2):
        raise KinematicsError(
            f"joint angles ({q1:.6g}, {q2:.6g}) rad do not close the loop (elbow distance {d:.6g} m)")
    a = (p.l1 * p.l1 - p.l2 * p.l2 + d * d) / (2.0 * d)
    height = math.sqrt(max(p.l1 * p.l1 - a * a, 0.0))
    ux, uy = vx / d, vy / d
    return (b1x + a * ux - assembly_mode * height * uy, b1y + a * uy + assembly_mode * height * ux)


def chain_terms(p: RobotParameters, x: float, y: float, q1: float, q2: float) -> tuple[ChainTerms, ChainTerms]:
    """Per-chain quantities (chains 1 and 2) of the velocity relation at the pose ``(x, y, q1, q2)``.

    ``p, x, y, q1, q2`` are as in the module docstring.
    """
    out = []
    for ax, ay, L, q in ((p.a1x, p.a1y, p.L1, q1), (p.a2x, p.a2y, p.L2, q2)):
        c, s = math.cos(q), math.sin(q)
        rx, ry = x - ax - L * c, y - ay - L * s
        out.append(ChainTerms(c, s, rx, ry, L * (-rx * s + ry * c)))
    return out[0], out[1]


def ik_jacobian(p: RobotParameters, x: float, y: float, q1: float,
                q2: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Inverse kinematic Jacobian ``J`` (``q' = J c'``) as a 2x2 tuple of rows.

    ``p, x, y, q1, q2`` are as in the module docstring; a serial singularity
    (``det A_q = 0``) raises :class:`KinematicsError`.
    """
    t1, t2 = chain_terms(p, x, y, q1, q2)
    if t1.den == 0.0 or t2.den == 0.0:
        raise KinematicsError(f"serial singularity at TCP ({x:.6g}, {y:.6g}) m")
    return ((t1.rx / t1.den, t1.ry / t1.den), (t2.rx / t2.den, t2.ry / t2.den))


def joint_rates(p: RobotParameters, x: float, y: float, vx: float, vy: float,
                q1: float, q2: float) -> tuple[float, float]:
    """Actuated joint rates ``(dq1, dq2)`` [rad/s] for a TCP velocity ``(vx, vy)`` [m/s].

    ``p, x, y, vx, vy, q1, q2`` are as in the module docstring; a serial singularity raises
    :class:`KinematicsError`.
    """
    (j11, j12), (j21, j22) = ik_jacobian(p, x, y, q1, q2)
    return j11 * vx + j12 * vy, j21 * vx + j22 * vy


def tcp_velocity(p: RobotParameters, x: float, y: float, q1: float, q2: float,
                 dq1: float, dq2: float) -> tuple[float, float]:
    """TCP velocity ``(vx, vy)`` [m/s] from joint rates: solves ``A_x c' = A_q q'``.

    ``p, x, y, q1, q2, dq1, dq2`` are as in the module docstring; a parallel singularity
    (``det A_x = 0``) raises :class:`KinematicsError`.
    """
    t1, t2 = chain_terms(p, x, y, q1, q2)
    det = t1.rx * t2.ry - t1.ry * t2.rx
    if det == 0.0:
        raise KinematicsError(f"parallel singularity at TCP ({x:.6g}, {y:.6g}) m")
    b1, b2 = t1.den * dq1, t2.den * dq2
    return (t2.ry * b1 - t1.ry * b2) / det, (-t2.rx * b1 + t1.rx * b2) / det


def singularity_margins(p: RobotParameters, x: float, y: float, q1: float, q2: float) -> tuple[float, float]:
    """Distances to both singularity types as ``|sin|`` of the critical angles.

    Parameters
    ----------
    p, x, y, q1, q2
        See the module docstring.

    Returns
    -------
    serial : float
        ``min_i |sin|`` of the angle between proximal and distal link i (0 at a type-1
        singularity, where ``det A_q = 0``).
    parallel : float
        ``|sin|`` of the angle between the two distal links (0 at a type-2 singularity,
        where ``det A_x = 0``).
    """
    t1, t2 = chain_terms(p, x, y, q1, q2)
    serial = min(abs(t1.den) / (p.L1 * p.l1), abs(t2.den) / (p.L2 * p.l2))
    parallel = abs(t1.rx * t2.ry - t1.ry * t2.rx) / (p.l1 * p.l2)
    return serial, parallel
