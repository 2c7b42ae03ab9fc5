"""Mass and energy balance of one cylinder chamber (eq. 2 generalised).

For a chamber of volume ``V`` holding air at pressure ``p`` and temperature ``T``, with mass flows
``q_j`` (positive into the chamber) whose inflowing air has temperature ``Tin_j``, the energy balance
``d(m cv T)/dt = cp*sum(q_in*Tin) - cp*sum(q_out)*T - p*dV/dt + Qdot`` with ``p V = m R T`` gives

* ``dp/dt = (k-1)/V * (Hdot + Qdot) - k*p*dV/dt / V``, with ``Hdot = cp*sum(max(q,0)*Tin - max(-q,0)*T)``;
* ``dT/dt = T*(dp/dt/p + dV/dt/V - R*T*mdot/(p*V))``.

This is the paper's eq. 2 (``mdot*Ts - p*vdot/cp + Q/cp = cv*(p*v)'/(cp*R)``, OCR-damaged; the
version here is derived from the first law and reduces to eq. 2 for inflow at ``Ts``) and, for slow
piston motion without heat transfer, to eq. 3-4. The simpler modes:

* ``adiabatic``: the same without ``Qdot``;
* ``isothermal``: ``T = T_supply``, ``dp/dt = R*Ts*mdot/V - p*dV/dt/V``;
* ``polytropic``: Richer & Hurmuzlu (2000) eq. 22,
  ``dp/dt = R*Ts/V*(alpha_in*m_in - alpha_out*m_out) - alpha*p*dV/dt/V``.
"""
from __future__ import annotations

import math

import casadi as ca


def wall_area(V, area):
    """Inner wall area of a cylindrical chamber of volume ``V`` and piston area ``area``, m^2."""
    bore = ca.sqrt(4.0 * area / math.pi)
    return 2.0 * area + math.pi * bore * V / area


def chamber_rates(p, T, V, Vdot, flows, area, P, options):
    """Return ``(dp/dt, dT/dt)`` of a chamber; ``dT/dt`` is 0 in the isothermal/polytropic modes.

    Parameters
    ----------
    p, T, V, Vdot : casadi expressions
        Pressure (Pa), temperature (K), volume (m^3) and its rate (m^3/s).
    flows : list of (q, Tin)
        Mass flow into the chamber (kg/s) and the temperature of air that flows in through it.
    area : casadi expression
        Piston area on this side, for the wall heat-transfer area.
    """
    R, k = P["R_gas"], P["kappa"]
    mdot = sum(q for q, _ in flows)
    mode = options.thermo
    if mode in ("full", "adiabatic"):
        cp = k * R / (k - 1.0)
        hdot = cp * sum(ca.fmax(q, 0.0) * Tin - ca.fmax(-q, 0.0) * T for q, Tin in flows)
        qdot = P["h_wall"] * wall_area(V, area) * (P["T_wall"] - T) if mode == "full" else 0.0
        pdot = (k - 1.0) / V * (hdot + qdot) - k * p * Vdot / V
        Tdot = T * (pdot / p + Vdot / V - R * T * mdot / (p * V))
        return pdot, Tdot
    Ts = P["T_supply"]
    if mode == "isothermal":
        return R * Ts * mdot / V - p * Vdot / V, 0.0
    m_in = sum(ca.fmax(q, 0.0) for q, _ in flows)
    m_out = sum(ca.fmax(-q, 0.0) for q, _ in flows)
    pdot = R * Ts / V * (options.alpha_in * m_in - options.alpha_out * m_out) - options.alpha * p * Vdot / V
    return pdot, 0.0
