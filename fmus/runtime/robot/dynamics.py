"""Task-space dynamics of the 5R parallel robot: ``tau = D(c) c'' + H(c, c')``.

The TCP position ``c = (x, y)`` is the generalised coordinate (valid away from
singularities). The equations come from Kane's method: every body's velocity is linear
in ``c'``, so the generalised inertia force is ``M_c(c) c'' + N(c, c')`` with

* proximal link i: rotation ``q_i`` about ``a_i``, inertia ``I_L + m_L L^2/4`` about ``a_i``;
* distal link i: centre of mass at ``(b_i + c)/2``, angle ``atan2(c - b_i)``, ``I_l`` about
  its centre (plus ``I_c`` on distal link 1, the end effector);
* the point mass ``m_c`` at the TCP;

and gravity ``G(c)`` along ``-y``. The actuated torques do virtual work ``tau . q' =
(J^T tau) . c'``, so ``J^T tau = M_c c'' + N + G`` and

    ``D = J^-T M_c``,  ``H = J^-T (N + G)``.

Everything is computed with Python floats (the plant integrates it four times per RK4
step; the controllers evaluate it every 10 ms); only :func:`task_space_dynamics` returns numpy arrays.

The functions share their arguments' names and meanings: ``p`` (:class:`RobotParameters`)
is the parameter set (real or identified); ``x, y`` is the TCP position [m] and ``vx, vy``
its velocity [m/s]; ``q1, q2`` are the actuated angles [rad] of that position (from
:func:`inverse_kinematics`), where a function takes them, and ``working_mode``
(``(int, int)``) is the working mode in which a function that does not take them computes
them by the inverse kinematics (which raises :class:`KinematicsError` out of reach).
"""

from __future__ import annotations

import math

import numpy as np

from .kinematics import ELBOWS_OUT, KinematicsError, chain_terms, inverse_kinematics
from .parameters import RobotParameters


def generalized_terms(p: RobotParameters, x: float, y: float, vx: float, vy: float,
                      q1: float, q2: float) -> tuple[float, float, float, float, float, float, float, float, float]:
    """Mass matrix, velocity and gravity terms in TCP coordinates, and ``J``.

    Parameters
    ----------
    p, x, y, vx, vy, q1, q2
        See the module docstring.

    Returns
    -------
    tuple
        ``(m11, m12, m22, f1, f2, j1x, j1y, j2x, j2y)`` with ``M_c = [[m11, m12], [m12, m22]]``,
        ``f = N(c, c') + G(c)`` and ``J = [[j1x, j1y], [j2x, j2y]]``, all floats.

    Raises
    ------
    KinematicsError
        At a serial singularity.
    """
    m11 = m22 = p.m_c
    m12 = 0.0
    f1 = 0.0
    f2 = p.m_c * p.g
    t1, t2 = chain_terms(p, x, y, q1, q2)
    rows = []
    for (c, s, rx, ry, den), L, m_L, I_L, m_l, I_rot in (
            (t1, p.L1, p.m_L1, p.I_L1, p.m_l1, p.I_l1 + p.I_c),
            (t2, p.L2, p.m_L2, p.I_L2, p.m_l2, p.I_l2)):
        if den == 0.0:
            raise KinematicsError(f"serial singularity at TCP ({x:.6g}, {y:.6g}) m")
        jx, jy = rx / den, ry / den
        rows.append((jx, jy))
        dq = jx * vx + jy * vy
        # relative velocity of the distal link ends and the centripetal part of q''
        rdx, rdy = vx + L * s * dq, vy - L * c * dq
        kappa = (rdx * rdx + rdy * rdy + L * (rx * c + ry * s) * dq * dq) / den
        # proximal link about its base joint
        J_L = I_L + 0.25 * m_L * L * L
        m11 += J_L * jx * jx
        m12 += J_L * jx * jy
        m22 += J_L * jy * jy
        f1 += J_L * kappa * jx + 0.5 * m_L * p.g * L * c * jx
        f2 += J_L * kappa * jy + 0.5 * m_L * p.g * L * c * jy
        # distal link: centre-of-mass velocity Jv c', angular velocity jw . c'
        v00, v01 = 0.5 * (1.0 - L * s * jx), -0.5 * L * s * jy
        v10, v11 = 0.5 * L * c * jx, 0.5 * (1.0 + L * c * jy)
        a0x = 0.5 * L * (-s * kappa - c * dq * dq)
        a0y = 0.5 * L * (c * kappa - s * dq * dq)
        m11 += m_l * (v00 * v00 + v10 * v10)
        m12 += m_l * (v00 * v01 + v10 * v11)
        m22 += m_l * (v01 * v01 + v11 * v11)
        f1 += m_l * (v00 * a0x + v10 * a0y + p.g * v10)
        f2 += m_l * (v01 * a0x + v11 * a0y + p.g * v11)
        l2 = rx * rx + ry * ry
        s00, s01 = 1.0 + L * s * jx, L * s * jy
        s10, s11 = -L * c * jx, 1.0 - L * c * jy
        wx = (-ry * s00 + rx * s10) / l2
        wy = (-ry * s01 + rx * s11) / l2
        alpha0 = L * (-ry * (s * kappa + c * dq * dq) + rx * (-c * kappa + s * dq * dq)) / l2
        m11 += I_rot * wx * wx
        m12 += I_rot * wx * wy
        m22 += I_rot * wy * wy
        f1 += I_rot * alpha0 * wx
        f2 += I_rot * alpha0 * wy
    (j1x, j1y), (j2x, j2y) = rows
    return m11, m12, m22, f1, f2, j1x, j1y, j2x, j2y


def _solve_transposed(j1x: float, j1y: float, j2x: float, j2y: float,
                      b1: float, b2: float) -> tuple[float, float]:
    """Solve ``J^T tau = b`` for ``tau``."""
    det = j1x * j2y - j2x * j1y
    if det == 0.0:
        raise KinematicsError("parallel singularity: J is not invertible")
    return (j2y * b1 - j2x * b2) / det, (-j1y * b1 + j1x * b2) / det


def dynamics_matrices(p: RobotParameters, x: float, y: float, vx: float, vy: float,
                      q1: float, q2: float) -> tuple[float, float, float, float, float, float]:
    """``D`` and ``H`` of ``tau = D c'' + H`` as floats at a known joint pose.

    The arguments ``p, x, y, vx, vy, q1, q2`` are as in the module docstring; a serial or
    parallel singularity raises :class:`KinematicsError`.

    Returns
    -------
    tuple of float
        ``(d11, d12, d21, d22, h1, h2)``.
    """
    m11, m12, m22, f1, f2, j1x, j1y, j2x, j2y = generalized_terms(p, x, y, vx, vy, q1, q2)
    d11, d21 = _solve_transposed(j1x, j1y, j2x, j2y, m11, m12)
    d12, d22 = _solve_transposed(j1x, j1y, j2x, j2y, m12, m22)
    h1, h2 = _solve_transposed(j1x, j1y, j2x, j2y, f1, f2)
    return d11, d12, d21, d22, h1, h2


def task_space_dynamics(p: RobotParameters, x: float, y: float, vx: float, vy: float,
                        working_mode: tuple[int, int] = ELBOWS_OUT) -> tuple[np.ndarray, np.ndarray]:
    """``D(c)`` (2x2) and ``H(c, c')`` (2,) of ``tau = D c'' + H`` at TCP state ``(x, y, vx, vy)``.

    Parameters
    ----------
    p, x, y, vx, vy, working_mode
        See the module docstring.

    Returns
    -------
    D : np.ndarray
        Shape (2, 2) [kg].
    H : np.ndarray
        Shape (2,) [N.m].
    """
    q1, q2 = inverse_kinematics(p, x, y, working_mode)
    d11, d12, d21, d22, h1, h2 = dynamics_matrices(p, x, y, vx, vy, q1, q2)
    return np.array([[d11, d12], [d21, d22]]), np.array([h1, h2])


def inverse_dynamics(p: RobotParameters, x: float, y: float, vx: float, vy: float,
                     ax: float, ay: float, working_mode: tuple[int, int] = ELBOWS_OUT) -> tuple[float, float]:
    """Actuated torques ``tau = D c'' + H`` [N.m] for a TCP acceleration ``(ax, ay)`` [m/s^2].

    Parameters
    ----------
    p, x, y, vx, vy
        See the module docstring.
    ax, ay : float
        TCP acceleration [m/s^2].
    working_mode : (int, int)
        See the module docstring.

    Returns
    -------
    (float, float)
        ``(tau1, tau2)`` [N.m].

    Raises
    ------
    KinematicsError
        If the pose is out of reach or at a singularity.
    """
    q1, q2 = inverse_kinematics(p, x, y, working_mode)
    m11, m12, m22, f1, f2, j1x, j1y, j2x, j2y = generalized_terms(p, x, y, vx, vy, q1, q2)
    return _solve_transposed(j1x, j1y, j2x, j2y,
                             m11 * ax + m12 * ay + f1, m12 * ax + m22 * ay + f2)


def forward_dynamics(p: RobotParameters, x: float, y: float, vx: float, vy: float,
                     tau1: float, tau2: float, q1: float, q2: float) -> tuple[float, float]:
    """TCP acceleration ``c'' = M_c^-1 (J^T tau - N - G)`` [m/s^2] at a known joint pose.

    Parameters
    ----------
    p, x, y, vx, vy, q1, q2
        See the module docstring.
    tau1, tau2 : float
        Actuated torques [N.m].

    Returns
    -------
    (float, float)
        ``(ax, ay)`` [m/s^2].
    """
    m11, m12, m22, f1, f2, j1x, j1y, j2x, j2y = generalized_terms(p, x, y, vx, vy, q1, q2)
    b1 = j1x * tau1 + j2x * tau2 - f1
    b2 = j1y * tau1 + j2y * tau2 - f2
    det = m11 * m22 - m12 * m12
    return (m22 * b1 - m12 * b2) / det, (-m12 * b1 + m11 * b2) / det


def kinetic_energy(p: RobotParameters, x: float, y: float, vx: float, vy: float,
                   working_mode: tuple[int, int] = ELBOWS_OUT) -> float:
    """Kinetic energy ``c'^T M_c c' / 2`` [J] of the whole mechanism.

    ``p, x, y, vx, vy, working_mode`` are as in the module docstring.
    """
    q1, q2 = inverse_kinematics(p, x, y, working_mode)
    m11, m12, m22, *_ = generalized_terms(p, x, y, vx, vy, q1, q2)
    return 0.5 * (m11 * vx * vx + 2.0 * m12 * vx * vy + m22 * vy * vy)


def potential_energy(p: RobotParameters, x: float, y: float,
                     working_mode: tuple[int, int] = ELBOWS_OUT) -> float:
    """Gravitational potential energy [J] (zero at y = 0 of every centre of mass).

    ``p, x, y, working_mode`` are as in the module docstring.
    """
    q1, q2 = inverse_kinematics(p, x, y, working_mode)
    y_b1 = p.a1y + p.L1 * math.sin(q1)
    y_b2 = p.a2y + p.L2 * math.sin(q2)
    heights = (p.m_c * y + p.m_L1 * (p.a1y + y_b1) / 2 + p.m_L2 * (p.a2y + y_b2) / 2
               + p.m_l1 * (y_b1 + y) / 2 + p.m_l2 * (y_b2 + y) / 2)
    return p.g * heights
