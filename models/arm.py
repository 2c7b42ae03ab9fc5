"""Arm kinematics and dynamics, eq. 1: ``J*beta'' + g(beta) = F*r(beta)``.

``y(beta)`` is the distance between the cylinder's attachment points; the moment arm of eq. 1 is
``r = -dy/dbeta`` (checked symbolically in the tests). The piston position used by the chambers is
``x_p = c - y(beta)``, so that ``dx_p/dbeta = r`` and a positive actuator force
``F = A_a*p_a - A_b*p_b`` produces the positive torque ``F*r`` of eq. 1.
"""
from __future__ import annotations

import math

import casadi as ca


def cylinder_length(beta, P):
    """``y(beta)`` of eq. 1 in m."""
    l2, l3, l4, l5 = P["l2"], P["l3"], P["l4"], P["l5"]
    return ca.sqrt(
        l2**2 + l3**2 + l4**2 + l5**2
        + 2.0 * ca.cos(beta) * (l3 * l4 - l2 * l5)
        - 2.0 * ca.sin(beta) * (l3 * l5 + l2 * l4)
    )


def moment_arm(beta, P):
    """``r(beta)`` of eq. 1 in m."""
    l2, l3, l4, l5 = P["l2"], P["l3"], P["l4"], P["l5"]
    return (ca.sin(beta) * (l3 * l4 - l2 * l5) + ca.cos(beta) * (l3 * l5 + l2 * l4)) / cylinder_length(beta, P)


def gravity_torque(beta, P):
    """``g(beta) = m g (l1 cos(beta) - l3 sin(beta))`` of eq. 1 in N m."""
    return P["m_arm"] * P["g"] * (P["l1"] * ca.cos(beta) - P["l3"] * ca.sin(beta))


def piston_offset(P):
    """The constant ``c`` of ``x_p = c - y(beta)``: ``cyl_offset`` or, when 0, midstroke at beta_mid."""
    beta_mid = P["beta_mid_counts"] * 2.0 * math.pi / P["counts_per_rev"]
    c_mid = cylinder_length(beta_mid, P) + 0.5 * P["stroke"]
    return ca.if_else(P["cyl_offset"] == 0.0, c_mid, P["cyl_offset"])


def piston_position(beta, P):
    """Piston position ``x_p`` in m, 0 at the chamber-A end, ``stroke`` at the B end."""
    return piston_offset(P) - cylinder_length(beta, P)


def friction_force(v, P):
    """Viscous plus tanh-smoothed Coulomb friction at the piston, N (opposes ``v``), optionally with
    a Stribeck peak at low speed (``friction_static_ratio`` > 1)."""
    # tanh(x) = 1 - 2/(exp(2x) + 1): one exp instead of libm's tanh (expm1 plus a branch), which
    # was 11 % of the CS FMU's step (issue 15); absolute error ~1e-16. 2x is clipped at +-80, where
    # tanh is +-1 to double precision, so that neither the value nor the Jacobian overflows.
    x2 = ca.fmin(ca.fmax(2.0 * v / P["friction_v_s"], -80.0), 80.0)
    coulomb = P["friction_coulomb"] * (1.0 - 2.0 / (ca.exp(x2) + 1.0))
    # Optional Stribeck peak (Armstrong-Helouvry et al. 1994; Olsson et al. 1998): the Coulomb level
    # becomes F_c*(1 + (s - 1)*exp(-(v/v_str)^2)), s = friction_static_ratio; at the default s = 1
    # the factor is exactly 1.0 and the force is the viscous-plus-Coulomb one bit for bit.
    vr = v / P["friction_stribeck_velocity"]
    stribeck = 1.0 + (P["friction_static_ratio"] - 1.0) * ca.exp(-vr * vr)
    return P["friction_viscous"] * v + coulomb * stribeck


def end_stop_force(x, v, P):
    """Stiff spring-damper contact at both stroke ends, N (positive pushes towards +x)."""
    pen_lo = ca.fmax(-x, 0.0)
    pen_hi = ca.fmax(x - P["stroke"], 0.0)
    contact = ca.if_else(pen_lo + pen_hi > 0.0, 1.0, 0.0)
    return P["stop_stiffness"] * (pen_lo - pen_hi) - contact * P["stop_damping"] * v
