"""The pneumatic arm plant assembled in CasADi: one source of truth for simulation, trim,
linearisation, FMU export and Modelica export.

States are scaled so that solvers see numbers of order one: ``z = x_SI / scale`` with pressures in
units of 1e5 Pa and temperatures of 300 K. The functions built here are

* ``f(z, u, p) -> dz/dt`` (scaled state derivative),
* ``h(z, u, p) -> y`` (outputs in SI),

with ``u`` the valve voltage in V and ``p`` the parameter vector in the order of
:data:`models.parameters.PAPER_PARAMETERS`, symbolic so that every parameter stays tunable.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import arm, valve
from .chambers import chamber_rates
from .parameters import PAPER_PARAMETERS, ModelOptions, ParameterSet

P_SCALE = 1.0e5
T_SCALE = 300.0

OUTPUTS = (
    ("beta", "rad", "arm angle (eq. 1)"),
    ("omega", "rad/s", "arm angular rate"),
    ("p_a", "Pa", "absolute pressure in chamber A"),
    ("p_b", "Pa", "absolute pressure in chamber B"),
    ("T_a", "K", "air temperature in chamber A"),
    ("T_b", "K", "air temperature in chamber B"),
    ("x_piston", "m", "piston position from the chamber-A end"),
    ("v_piston", "m/s", "piston velocity"),
    ("force", "N", "pneumatic actuator force A_a p_a - A_b p_b - (A_a - A_b) p_atm"),
    ("dp", "Pa", "pressure difference p_a - p_b"),
    ("mdot_a", "kg/s", "net mass flow into chamber A"),
    ("mdot_b", "kg/s", "net mass flow into chamber B"),
    ("spool", "1", "spool opening as a fraction of full opening"),
)


@dataclass(frozen=True)
class StateInfo:
    name: str
    unit: str
    scale: float
    description: str


@dataclass
class PlantModel:
    """Symbolic plant for one :class:`~models.parameters.ModelOptions`.

    Build with :func:`build_plant`. Attributes ``f`` and ``h`` are CasADi Functions; ``expr`` holds
    the symbols and expressions for code generation.
    """

    options: ModelOptions
    states: list[StateInfo]
    f: ca.Function
    h: ca.Function
    expr: dict = field(repr=False)

    input_name: str = "u_valve"   # [V]

    @property
    def nx(self) -> int:
        return len(self.states)

    @property
    def state_names(self) -> list[str]:
        return [s.name for s in self.states]

    @property
    def scale(self) -> np.ndarray:
        return np.array([s.scale for s in self.states])

    @property
    def output_names(self) -> list[str]:
        return [o[0] for o in OUTPUTS]

    @property
    def output_units(self) -> list[str]:
        return [o[1] for o in OUTPUTS]

    def output_index(self, name: str) -> int:
        return self.output_names.index(name)

    def state_index(self, name: str) -> int:
        return self.state_names.index(name)

    def to_scaled(self, x_si) -> np.ndarray:
        return np.asarray(x_si, dtype=float) / self.scale

    def to_si(self, z) -> np.ndarray:
        return np.asarray(z, dtype=float) * self.scale

    def rhs_si(self, x_si, u, params: ParameterSet) -> np.ndarray:
        """``dx/dt`` in SI at state ``x_si`` (numbers), for tests and users."""
        z = self.to_scaled(x_si)
        return np.asarray(self.f(z, u, params.vector())).ravel() * self.scale

    def outputs(self, z, u, params: ParameterSet) -> dict[str, float]:
        y = np.asarray(self.h(z, u, params.vector())).ravel()
        return dict(zip(self.output_names, y))


def parameter_symbols(sym=ca.SX):
    """Parameter vector symbol and a dict name -> element."""
    p = sym.sym("p", len(PAPER_PARAMETERS))
    return p, {par.name: p[i] for i, par in enumerate(PAPER_PARAMETERS)}


def state_list(options: ModelOptions) -> list[StateInfo]:
    s = [
        StateInfo("beta", "rad", 1.0, "arm angle"),
        StateInfo("omega", "rad/s", 1.0, "arm angular rate"),
        StateInfo("p_a", "Pa", P_SCALE, "pressure in chamber A"),
        StateInfo("p_b", "Pa", P_SCALE, "pressure in chamber B"),
    ]
    if options.thermo in ("full", "adiabatic"):
        s += [StateInfo("T_a", "K", T_SCALE, "temperature in chamber A"),
              StateInfo("T_b", "K", T_SCALE, "temperature in chamber B")]
    if options.spool_order >= 1:
        s.append(StateInfo("spool", "1", 1.0, "spool opening fraction"))
    if options.spool_order == 2:
        s.append(StateInfo("spool_rate", "1/s", 100.0, "spool opening rate"))
    return s


def plant_equations(x: dict, u, P: dict, options: ModelOptions, compiled: bool = False):
    """SI state derivatives and outputs as casadi expressions.

    ``x`` maps state names to expressions (SI); returns ``(xdot: dict, outputs: dict)``.
    ``compiled``: the orifice flows in the form the FMUs' C code is generated from
    (:func:`models.valve.flow_function`).
    """
    beta, omega, pa, pb = x["beta"], x["omega"], x["p_a"], x["p_b"]
    thermal = options.thermo in ("full", "adiabatic")
    Ta = x["T_a"] if thermal else P["T_supply"]
    Tb = x["T_b"] if thermal else P["T_supply"]

    # Valve: spool opening from the voltage, optionally through spool dynamics (paper: ~30 Hz).
    xi_cmd = valve.spool_fraction(u, P)
    xdot = {}
    if options.spool_order == 0:
        xi = xi_cmd
    else:
        wn = 2.0 * np.pi * P["spool_bandwidth"]
        xi = x["spool"]
        if options.spool_order == 1:
            xdot["spool"] = wn * (xi_cmd - xi)
        else:
            xdot["spool"] = x["spool_rate"]
            xdot["spool_rate"] = wn**2 * (xi_cmd - xi) - 2.0 * P["spool_damping"] * wn * x["spool_rate"]
    a_sa, a_ae, a_sb, a_be = valve.port_areas(xi, P)
    ps, patm, Ts, Tatm = P["p_supply"], P["p_atm"], P["T_supply"], P["T_atm"]
    q_sa = valve.orifice_flow(ps, pa, Ts, Ta, a_sa, P, compiled)
    q_ae = valve.orifice_flow(pa, patm, Ta, Tatm, a_ae, P, compiled)
    q_sb = valve.orifice_flow(ps, pb, Ts, Tb, a_sb, P, compiled)
    q_be = valve.orifice_flow(pb, patm, Tb, Tatm, a_be, P, compiled)

    # Kinematics: x_p = c - y(beta), so v_p = r(beta)*omega.
    r = arm.moment_arm(beta, P)
    xp = arm.piston_position(beta, P)
    vp = r * omega
    Aa, Ab = P["A_a"], P["A_b"]
    Va = Aa * (xp + P["x_dead_a"])
    Vb = Ab * (P["stroke"] - xp + P["x_dead_b"])

    flows_a = [(q_sa, Ts), (-q_ae, Tatm)]
    flows_b = [(q_sb, Ts), (-q_be, Tatm)]
    pa_dot, Ta_dot = chamber_rates(pa, Ta, Va, Aa * vp, flows_a, Aa, P, options)
    pb_dot, Tb_dot = chamber_rates(pb, Tb, Vb, -Ab * vp, flows_b, Ab, P, options)

    force = Aa * pa - Ab * pb - (Aa - Ab) * patm
    f_piston = force - arm.friction_force(vp, P) + arm.end_stop_force(xp, vp, P)
    omega_dot = (f_piston * r - arm.gravity_torque(beta, P)) / P["J"]  # eq. 1

    xdot.update({"beta": omega, "omega": omega_dot, "p_a": pa_dot, "p_b": pb_dot})
    if thermal:
        xdot.update({"T_a": Ta_dot, "T_b": Tb_dot})
    outputs = {
        "beta": beta, "omega": omega, "p_a": pa, "p_b": pb, "T_a": Ta, "T_b": Tb,
        "x_piston": xp, "v_piston": vp, "force": force, "dp": pa - pb,
        "mdot_a": q_sa - q_ae, "mdot_b": q_sb - q_be, "spool": xi,
    }
    return xdot, outputs


def build_plant(options: ModelOptions | None = None, sym=ca.SX) -> PlantModel:
    """Assemble the plant for ``options`` (default: full thermodynamics, no spool dynamics).

    Built once per (options, symbol type) and shared: the CasADi graph does not depend on the
    parameter values, which enter as the symbolic vector ``p``.
    """
    return _build_plant(options or ModelOptions(), sym)


def compiled_rhs(model: PlantModel):
    """The scaled state derivatives of ``model`` (``expr["zdot"]``, in its symbols) with the orifice
    flows in the form the FMUs' C code is generated from (:func:`models.valve.flow_function`:
    the same values under the FMUs' compiler flags, the choked flow a parameter term)."""
    z, u, p = model.expr["z"], model.expr["u"], model.expr["p"]
    P = {par.name: p[i] for i, par in enumerate(PAPER_PARAMETERS)}
    x = {s.name: z[i] * s.scale for i, s in enumerate(model.states)}
    xdot, _ = plant_equations(x, u, P, model.options, compiled=True)
    return ca.vertcat(*[xdot[s.name] / s.scale for s in model.states])


@functools.lru_cache(maxsize=16)
def _build_plant(options: ModelOptions, sym) -> PlantModel:
    states = state_list(options)
    z = sym.sym("z", len(states))
    u = sym.sym("u")
    p, P = parameter_symbols(sym)
    x = {s.name: z[i] * s.scale for i, s in enumerate(states)}
    xdot, outs = plant_equations(x, u, P, options)
    zdot = ca.vertcat(*[xdot[s.name] / s.scale for s in states])
    y = ca.vertcat(*[outs[name] for name, _, _ in OUTPUTS])
    f = ca.Function("f", [z, u, p], [zdot], ["z", "u", "p"], ["zdot"])
    h = ca.Function("h", [z, u, p], [y], ["z", "u", "p"], ["y"])
    return PlantModel(options, states, f, h, {"z": z, "u": u, "p": p, "zdot": zdot, "y": y})
