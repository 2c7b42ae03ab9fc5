"""Four-way servovalve: spool opening, port areas and orifice mass flow.

Orifice flow after Richer & Hurmuzlu (2000, eqs. 39-40), Sanville form, with upstream pressure
``pu``, downstream ``pd`` and ratio ``r = pd/pu``:

* choked (``r <= Pcr = 0.528``): ``mdot = Cf*A*C1*pu/sqrt(Tu)``;
* subsonic: ``mdot = Cf*A*C2*pu/sqrt(Tu) * r**(1/k) * sqrt(1 - r**((k-1)/k))``.

The paper's remark after eq. 6 ("supersonic flow occurs when the ratio ... is less than .528") is
this switch. The subsonic formula is evaluated at ``max(r, Pcr)``, which is the choked value exactly
(``C1 = C2*Pcr**(1/k)*sqrt(1-Pcr**((k-1)/k))``), so value and slope are continuous at ``Pcr``.

Near ``r = 1`` the square root has an infinite slope; it is replaced by Modelica's ``regRoot``,
``s/(s**2 + d**2)**(1/4)``, with ``d`` set from ``flow_reg_ratio``: the flow then goes to zero
linearly (a laminar band) with a finite Jacobian, and the function is odd so reverse flow through
an orifice is handled by swapping upstream and downstream.
"""
from __future__ import annotations

import casadi as ca


def critical_ratio(kappa):
    """Critical pressure ratio ``(2/(k+1))**(k/(k-1))`` (0.528 for air)."""
    return (2.0 / (kappa + 1.0)) ** (kappa / (kappa - 1.0))


def flow_constants(R, kappa):
    """``C1``, ``C2`` of Richer & Hurmuzlu eq. 40 in SI (0.0404, 0.1562 for air)."""
    c1 = ca.sqrt(kappa / R * (2.0 / (kappa + 1.0)) ** ((kappa + 1.0) / (kappa - 1.0)))
    c2 = ca.sqrt(2.0 * kappa / (R * (kappa - 1.0)))
    return c1, c2


def reg_root(s, delta):
    """Smooth odd square root ``s/(s^2+delta^2)^(1/4)`` (Modelica ``regRoot``)."""
    return s / ca.sqrt(ca.sqrt(s * s + delta * delta))


def flow_function(ratio, P, compiled=False):
    """Dimensionless flow function ``psi(r)`` so that ``mdot = Cf*A*pu/sqrt(Tu)*psi(r)``.

    ``psi`` is constant (choked) for ``r <= 0.528`` and falls to 0 at ``r = 1``.

    ``compiled``: the form the FMUs' C code is generated from (fmu/ccode.py), the same values as
    the plain form, written so that the choked value ``psi(Pcr)`` is a term of the parameters
    alone: evaluated once per parameter change instead of the log, exp, two square roots and two
    divisions of each choked orifice at every stage (the exhaust edges at the paper's pressures;
    issue 24).
    """
    k = P["kappa"]
    _, c2 = flow_constants(P["R_gas"], k)
    pcr = critical_ratio(k)
    e = (k - 1.0) / k
    # The regularisation width is the value of 1 - r**e where the laminar band starts.
    delta = 1.0 - P["flow_reg_ratio"] ** e
    # compiled: log(r) / k as GCC's -freciprocal-math computes it in the FMU (the four divisions
    # by kappa become products with one 1/kappa), explicitly, so that the value does not depend on
    # how many divisions by kappa are left in the generated function; 2/(2k) is 1/k to the bit
    # (CasADi would turn a product with 1/k back into a division)
    inv_k = 2.0 / (2.0 * k)

    def psi(r):
        # r**e = r / r**(1/k) since e = 1 - 1/k: one log and one exp per orifice instead of a log
        # and two exps (this runs inside the FMU's solver at every stage; measured in issue 15).
        s = ca.exp(ca.log(r) * inv_k) if compiled else ca.exp(ca.log(r) / k)
        return c2 * s * reg_root(1.0 - r / s, delta)

    r = ca.fmax(ratio, pcr)
    if compiled:
        # the same value on either side (max gives Pcr for a NaN ratio, as the test does); r, not
        # ratio, in the subsonic branch keeps the expressions GCC sees there, and so its
        # -freciprocal-math rewrites (ratio is a quotient: r / s would become pd / (pu * s))
        return ca.if_else(ratio > pcr, psi(r), psi(pcr))
    return psi(r)


def orifice_flow(p1, p2, T1, T2, area, P, compiled=False):
    """Mass flow from port 1 to port 2 through ``area`` (negative when it runs 2 -> 1), kg/s.

    The upstream side is the higher pressure; the flow function is evaluated once, on the
    ratio of the lower to the higher pressure, and signed. ``compiled``: see :func:`flow_function`.
    """
    fwd = p1 >= p2
    pu = ca.fmax(p1, p2)
    pd = ca.fmin(p1, p2)
    Tu = ca.if_else(fwd, T1, T2)
    sign = ca.if_else(fwd, 1.0, -1.0)
    return sign * P["Cf"] * area * pu / ca.sqrt(Tu) * flow_function(pd / pu, P, compiled)


def spool_fraction(u, P):
    """Spool opening as a fraction of full opening, saturated at +/-1 (``u`` in V)."""
    return ca.fmin(ca.fmax(u / P["valve_u_max"], -1.0), 1.0)


def port_areas(xi, P):
    """Areas of the four metering edges S->A, A->E, S->B, B->E for spool fraction ``xi``.

    Positive ``xi`` connects supply to A and B to exhaust. The underlap keeps all four edges open
    by ``valve_underlap`` at null, which gives the null flow gains the linearisation needs. A
    negative ``valve_underlap`` is an overlap: every edge stays closed (up to ``valve_leak_area``)
    while ``|xi| <= -valve_underlap``, the valve's dead band, and opens linearly beyond it.
    """
    amax, lap, leak = P["valve_area_max"], P["valve_underlap"], P["valve_leak_area"]
    a_sa = amax * ca.fmax(xi + lap, 0.0) + leak
    a_ae = amax * ca.fmax(-xi + lap, 0.0) + leak
    a_sb = amax * ca.fmax(-xi + lap, 0.0) + leak
    a_be = amax * ca.fmax(xi + lap, 0.0) + leak
    return a_sa, a_ae, a_sb, a_be
