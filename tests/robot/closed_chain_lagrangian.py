"""An independent second formulation of the 5R dynamics, for tests only.

Joint-space Lagrangian of the open tree with coordinates ``s = (q1, q2, phi1, phi2)``
(``phi_i`` the absolute angle of distal link i), closed by the loop constraint
``c_1(s) = c_2(s)`` with Lagrange multipliers:

    ``M_s(s) s'' + C(s, s') + dV/ds = S tau + G(s)^T lambda``,  ``G = d(c_1 - c_2)/ds``.

The Coriolis vector comes from ``C = M_s' s' - 1/2 d(s'^T M_s s')/ds`` with the derivatives
of ``M_s`` taken by complex-step differentiation (exact to round-off). The kinematics are
solved here too (circle intersections and 2x2 solves), so nothing is shared with the
package's task-space formulation but the parameter set.
"""

from __future__ import annotations

import numpy as np


def _e(a):
    return np.array([np.cos(a), np.sin(a)])


def _ep(a):
    return np.array([-np.sin(a), np.cos(a)])


def _bodies(p, s):
    """(mass, inertia, position Jacobian 2x4, angle row 1x4) of every body at ``s``."""
    q1, q2, f1, f2 = s
    z = np.zeros(2, dtype=s.dtype)
    bodies = []
    # proximal links, centre of mass at mid-link
    bodies.append((p.m_L1, p.I_L1, np.column_stack([p.L1 / 2 * _ep(q1), z, z, z]), [1, 0, 0, 0]))
    bodies.append((p.m_L2, p.I_L2, np.column_stack([z, p.L2 / 2 * _ep(q2), z, z]), [0, 1, 0, 0]))
    # distal links (the end-effector inertia I_c rides on distal link 1)
    bodies.append((p.m_l1, p.I_l1 + p.I_c, np.column_stack([p.L1 * _ep(q1), z, p.l1 / 2 * _ep(f1), z]), [0, 0, 1, 0]))
    bodies.append((p.m_l2, p.I_l2, np.column_stack([z, p.L2 * _ep(q2), z, p.l2 / 2 * _ep(f2)]), [0, 0, 0, 1]))
    # TCP point mass, reached through chain 1
    bodies.append((p.m_c, 0.0, np.column_stack([p.L1 * _ep(q1), z, p.l1 * _ep(f1), z]), [0, 0, 0, 0]))
    return bodies


def mass_matrix(p, s):
    """Open-tree mass matrix ``M_s(s)`` (4x4); works for complex ``s``."""
    s = np.asarray(s)
    M = np.zeros((4, 4), dtype=s.dtype)
    for m, inertia, Jp, Ja in _bodies(p, s):
        Ja = np.array(Ja, dtype=float)
        M = M + m * Jp.T @ Jp + inertia * np.outer(Ja, Ja)
    return M


def gravity_gradient(p, s):
    """``dV/ds`` with ``V = g * sum(m * y_com)``."""
    return sum(m * p.g * Jp[1, :] for m, _, Jp, _ in _bodies(p, np.asarray(s, dtype=float)))


def coriolis(p, s, ds, h=1e-30):
    """``C(s, s') = M_s' s' - 1/2 d(s'^T M_s s')/ds`` by complex-step derivatives."""
    dM = [np.imag(mass_matrix(p, s + 1j * h * np.eye(4)[k])) / h for k in range(4)]
    M_dot = sum(dM[k] * ds[k] for k in range(4))
    grad = np.array([ds @ dM[k] @ ds for k in range(4)])
    return M_dot @ ds - 0.5 * grad


def _circle_intersection(p0, r0, p1, r1, side):
    d = np.linalg.norm(p1 - p0)
    a = (r0 ** 2 - r1 ** 2 + d ** 2) / (2 * d)
    h = np.sqrt(r0 ** 2 - a ** 2)
    u = (p1 - p0) / d
    return p0 + a * u + side * h * np.array([-u[1], u[0]])


def closed_chain_coordinates(p, c, dc, ddc, working_mode=(1, -1)):
    """``s, s', s''`` of the tree for a TCP state, elbows on the ``working_mode`` side."""
    a = [np.array([p.a1x, p.a1y]), np.array([p.a2x, p.a2y])]
    L, l = [p.L1, p.L2], [p.l1, p.l2]
    s, ds, dds = np.zeros(4), np.zeros(4), np.zeros(4)
    for i in range(2):
        # elbow: on the circle about a_i and the circle about c; working mode +1 puts it
        # counter-clockwise of the base-to-TCP direction, as q_i = gamma_i + beta_i does
        b = _circle_intersection(a[i], L[i], c, l[i], working_mode[i])
        q = np.arctan2(*(b - a[i])[::-1])
        f = np.arctan2(*(c - b)[::-1])
        A = np.column_stack([L[i] * _ep(q), l[i] * _ep(f)])
        rates = np.linalg.solve(A, dc)
        acc = np.linalg.solve(A, ddc + L[i] * _e(q) * rates[0] ** 2 + l[i] * _e(f) * rates[1] ** 2)
        s[[i, 2 + i]], ds[[i, 2 + i]], dds[[i, 2 + i]] = (q, f), rates, acc
    return s, ds, dds


def torques_closed_chain(p, c, dc, ddc, working_mode=(1, -1)):
    """Actuated torques for a TCP state and acceleration, from the constrained Lagrangian."""
    c, dc, ddc = (np.asarray(v, dtype=float) for v in (c, dc, ddc))
    s, ds, dds = closed_chain_coordinates(p, c, dc, ddc, working_mode)
    rhs = mass_matrix(p, s) @ dds + coriolis(p, s, ds) + gravity_gradient(p, s)
    q1, q2, f1, f2 = s
    G = np.column_stack([p.L1 * _ep(q1), -p.L2 * _ep(q2), p.l1 * _ep(f1), -p.l2 * _ep(f2)])
    S = np.vstack([np.eye(2), np.zeros((2, 2))])
    sol = np.linalg.solve(np.hstack([S, G.T]), rhs)
    return sol[:2]
