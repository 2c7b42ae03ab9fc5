"""Export of the plant as a readable, self-contained Modelica model.

:func:`write_modelica` writes the equations of :func:`models.plant.plant_equations` -- the same valve,
orifice, chamber and arm equations, term by term -- as ONE top-level class, the model
``PneumaticArm`` (so that two variants in one folder or workspace cannot clash), with

* its helper functions as local classes (``PneumaticArm.orificeFlow`` ...);
* every plant parameter (:data:`models.parameters.PLANT_PARAMETERS`) as a ``parameter Real`` with
  unit, ``min``/``max``, value, description and source; the controller settings (``kp``,
  ``dp_command_gain``, ``control_rate``) and, at spool order 0 or 1, the unused spool parameters
  are left out;
* the valve voltage as ``input Real u_valve(unit="V")``;
* the states of the selected :class:`~models.parameters.ModelOptions` (thermodynamic mode, spool
  order) with ``start`` values from the trim at ``beta_mid_counts``, ``nominal`` values equal to
  the scaling of :func:`models.plant.build_plant` and ``min = 0`` on pressures and temperatures;
* the outputs of :data:`models.plant.OUTPUTS` (``beta``, ``omega``, ``p_a`` ... are both states and
  outputs);
* an ``experiment`` annotation (0..2 s, Tolerance 1e-8, Interval 1/9100 s, as the FMUs'
  DefaultExperiment) and ``Documentation``.

The model is event-free: every switch (the 0.528 choked/subsonic switch written as
``max(r, Pcr)``, reverse flow through an orifice, spool saturation, the metering-edge areas, the
enthalpy flow direction, the end-stop contact) sits inside a small Modelica function, and
relations in functions do not generate events (Modelica 3.2r2+, ``GenerateEvents = false`` by
default). No function calls another one, so ``regRoot`` and the flow function are written out
inside ``orificeFlow``. tests/test_modelica.py compiles and simulates the file with rumoca and
compares it with the CasADi reference.
"""
from __future__ import annotations

import math
import os
import re
from pathlib import Path

from .atomic import atomic_write_bytes
from .parameters import PLANT_PARAMETERS, ModelOptions, ParameterSet
from .plant import OUTPUTS, build_plant, state_list
from .trim import find_trim

_IDENT = re.compile(r"^[A-Za-z][A-Za-z0-9]*(_[A-Za-z0-9]+)*$")


def _num(x: float) -> str:
    """Shortest round-trip decimal that Modelica reads (``repr`` of a finite float)."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"cannot write the non-finite number {x!r} to Modelica")
    return repr(x)


def _str(s: str) -> str:
    """A Modelica string literal."""
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _functions(m: str) -> str:
    """The helper functions, prefixed with the model name ``m``."""
    return f'''\
function {m}_orificeFlow "Mass flow from port 1 to port 2 (negative when it runs 2 -> 1), Richer & Hurmuzlu eqs. 39-40"
  input Real p1(unit="Pa");
  input Real p2(unit="Pa");
  input Real T1(unit="K") "temperature of air leaving port 1";
  input Real T2(unit="K") "temperature of air leaving port 2";
  input Real A(unit="m2") "orifice area";
  input Real Cf(unit="1") "discharge coefficient";
  input Real kappa(unit="1") "ratio of specific heats";
  input Real C2 "subsonic flow constant of Richer & Hurmuzlu eq. 40";
  input Real Pcr(unit="1") "critical pressure ratio (0.528 for air)";
  input Real delta(unit="1") "regRoot width in 1 - r^((kappa-1)/kappa)";
  output Real m_flow(unit="kg/s");
protected
  Real pu(unit="Pa") "upstream pressure";
  Real pd(unit="Pa") "downstream pressure";
  Real Tu(unit="K") "upstream temperature";
  Real direction(unit="1") "+1 for flow 1 -> 2, -1 for 2 -> 1";
  Real r(unit="1") "pressure ratio pd/pu, held at Pcr in choked flow";
  Real s(unit="1") "1 - r^((kappa-1)/kappa)";
algorithm
  // Reverse flow: swap upstream and downstream.
  if p1 >= p2 then
    pu := p1;
    pd := p2;
    Tu := T1;
    direction := 1;
  else
    pu := p2;
    pd := p1;
    Tu := T2;
    direction := -1;
  end if;
  // Choked below Pcr: the subsonic formula at r = Pcr is the choked value exactly (C1 of eq. 40).
  r := max(pd/pu, Pcr);
  s := 1 - r^((kappa - 1)/kappa);
  // Subsonic flow function with sqrt(s) replaced by regRoot(s, delta) = s/(s^2 + delta^2)^(1/4)
  // (Modelica.Fluid.Utilities.regRoot): a laminar band with finite slope as r -> 1.
  m_flow := direction*(Cf*A*pu/sqrt(Tu))*(C2*r^(1/kappa)*(s/(s*s + delta*delta)^0.25));
end {m}_orificeFlow;

function {m}_positivePart "max(x, 0) without events"
  input Real x;
  output Real y;
algorithm
  y := max(x, 0);
end {m}_positivePart;

function {m}_limit "x limited to [lo, hi] without events"
  input Real x;
  input Real lo;
  input Real hi;
  output Real y;
algorithm
  y := min(max(x, lo), hi);
end {m}_limit;

function {m}_cylinderLength "Distance y(beta) between the cylinder attachment points (eq. 1)"
  input Real beta(unit="rad");
  input Real l2(unit="m");
  input Real l3(unit="m");
  input Real l4(unit="m");
  input Real l5(unit="m");
  output Real y(unit="m");
algorithm
  y := sqrt(l2^2 + l3^2 + l4^2 + l5^2 + 2*cos(beta)*(l3*l4 - l2*l5) - 2*sin(beta)*(l3*l5 + l2*l4));
end {m}_cylinderLength;

function {m}_pistonOffset "c of x_piston = c - y(beta): cyl_offset, or the midstroke value c_mid when cyl_offset = 0"
  input Real cyl_offset(unit="m");
  input Real c_mid(unit="m") "y(beta_mid) + stroke/2";
  output Real c(unit="m");
algorithm
  if cyl_offset == 0 then
    c := c_mid;
  else
    c := cyl_offset;
  end if;
end {m}_pistonOffset;

function {m}_endStopForce "Stiff spring-damper contact at both stroke ends (positive pushes towards +x)"
  input Real x(unit="m");
  input Real v(unit="m/s");
  input Real stroke(unit="m");
  input Real k(unit="N/m");
  input Real d(unit="N.s/m");
  output Real F(unit="N");
protected
  Real pen_lo(unit="m");
  Real pen_hi(unit="m");
  Real contact(unit="1");
algorithm
  pen_lo := max(-x, 0);
  pen_hi := max(x - stroke, 0);
  if pen_lo + pen_hi > 0 then
    contact := 1;
  else
    contact := 0;
  end if;
  F := k*(pen_lo - pen_hi) - contact*d*v;
end {m}_endStopForce;
'''


_PI = _num(math.pi)

#: Spool parameters and the lowest spool order whose equations use them.
_SPOOL_PARAMETERS = {"spool_bandwidth": 1, "spool_damping": 2}

#: ``min`` of the state variables: absolute pressures and temperatures are positive.
_STATE_MIN = {"p_a": "0", "p_b": "0", "T_a": "0", "T_b": "0"}

_THERMO_TEXT = {
    "full": "energy balance with wall heat transfer (eq. 2 generalised)",
    "adiabatic": "energy balance without heat transfer",
    "isothermal": "isothermal at T_supply",
    "polytropic": "polytropic pressure equation (Richer & Hurmuzlu 2000, eq. 22)",
}


def modelica_text(params: ParameterSet, options: ModelOptions | None = None,
                  model_name: str = "PneumaticArm") -> str:
    """The Modelica source of the plant for ``params`` and ``options`` (default ``params.options``)."""
    options = options or params.options
    if not isinstance(model_name, str) or not _IDENT.match(model_name):
        raise ValueError(
            f"model name {model_name!r} is not a valid identifier (letters and digits, single "
            "underscores between them)"
        )
    params.validate()
    model = build_plant(options)
    trim = find_trim(params["beta_mid_counts"], params, model=model)
    thermal = options.thermo in ("full", "adiabatic")
    m = model_name
    L: list[str] = []
    add = L.append

    add(f"// {m}: pneumatic servo-actuator arm after Bobrow & Jabbari, written by pneumo-cosim")
    add("// (models/modelica.py) from the equations of models/plant.py. Do not edit; regenerate with")
    add("//   pneumo export-modelica --thermo MODE --out FILE.mo")
    add(f"// Options: thermo = {options.thermo} ({_THERMO_TEXT[options.thermo]}), "
        f"spool_order = {options.spool_order}.")
    add(f'model {m} "Pneumatic servo-actuator arm (Bobrow & Jabbari), thermo = {options.thermo}, '
        f'spool order {options.spool_order}"')
    add("  // ---------------------------------------------------------------- functions (local classes)")
    add("".join(("  " + line if line else line) + "\n" for line in _functions(m).splitlines()))

    # ---------------------------------------------------------------- parameters
    add("  // ---------------------------------------------------------------- parameters (SI)")
    for p in PLANT_PARAMETERS:
        if p.name in _SPOOL_PARAMETERS and options.spool_order < _SPOOL_PARAMETERS[p.name]:
            continue   # the equations of this spool order do not use it
        text = f"{p.description} ({p.source})"
        lo, hi = p.fmi_bounds()
        rng = (f", min={_num(lo)}" if lo is not None else "") + (f", max={_num(hi)}" if hi is not None else "")
        add(f"  parameter Real {p.name}(unit={_str(p.unit)}{rng}) = {_num(params[p.name])} {_str(text)};")
    if options.thermo == "polytropic":
        add("  // polytropic exponents (structural options, ModelOptions)")
        add(f'  parameter Real alpha_in(unit="1") = {_num(options.alpha_in)} '
            '"polytropic exponent of inflow (Richer & Hurmuzlu 2000, eq. 22)";')
        add(f'  parameter Real alpha_out(unit="1") = {_num(options.alpha_out)} '
            '"polytropic exponent of outflow (Richer & Hurmuzlu 2000, eq. 22)";')
        add(f'  parameter Real alpha(unit="1") = {_num(options.alpha)} '
            '"polytropic exponent of the volume change (Richer & Hurmuzlu 2000, eq. 22)";')
    add("")
    add("  // ---------------------------------------------------------------- derived constants")
    add(f'  constant Real pi = {_PI};')
    add('  final parameter Real Pcr(unit="1") = (2/(kappa + 1))^(kappa/(kappa - 1)) '
        '"critical pressure ratio (0.528 for air)";')
    add('  final parameter Real C2 = sqrt(2*kappa/(R_gas*(kappa - 1))) '
        '"subsonic flow constant C2 of Richer & Hurmuzlu eq. 40 (0.1562 for air), unit s.K^(1/2)/m";')
    add('  final parameter Real flow_delta(unit="1") = 1 - flow_reg_ratio^((kappa - 1)/kappa) '
        '"regRoot width: 1 - r^((kappa-1)/kappa) where the laminar band starts";')
    add('  final parameter Real beta_mid(unit="rad") = beta_mid_counts*2*pi/counts_per_rev '
        '"arm angle at midstroke";')
    add(f'  final parameter Real c_mid(unit="m") = {m}_cylinderLength(beta_mid, l2, l3, l4, l5) + 0.5*stroke '
        '"x_piston offset that puts beta_mid at midstroke";')
    add(f'  final parameter Real x_offset(unit="m") = {m}_pistonOffset(cyl_offset, c_mid) '
        '"c in x_piston = c - y(beta)";')
    if thermal:
        add('  final parameter Real cp(unit="J/(kg.K)") = kappa*R_gas/(kappa - 1) '
            '"specific heat at constant pressure";')
    if options.thermo == "full":
        add('  final parameter Real bore_a(unit="m") = sqrt(4*A_a/pi) "bore on the A side";')
        add('  final parameter Real bore_b(unit="m") = sqrt(4*A_b/pi) "bore on the B side";')
    if options.spool_order >= 1:
        add('  final parameter Real w_spool(unit="rad/s") = 2*pi*spool_bandwidth '
            '"spool natural frequency";')
    add("")

    # ---------------------------------------------------------------- input, states, outputs
    add("  // ---------------------------------------------------------------- input")
    add(f'  input Real u_valve(unit="V", start={_num(trim.u)}) '
        '"servovalve voltage (start: trim voltage at beta_mid_counts)";')
    add("")
    add(f"  // ---------------------------------------------------------------- states (start: trim at "
        f"beta = {_num(params['beta_mid_counts'])} counts)")
    out_desc = {name: (unit, desc) for name, unit, desc in OUTPUTS}
    state_names = set()
    for s in state_list(options):
        state_names.add(s.name)
        prefix = "output " if s.name in out_desc else ""
        desc = out_desc[s.name][1] if s.name in out_desc else s.description
        mn = f", min={_STATE_MIN[s.name]}" if s.name in _STATE_MIN else ""
        add(f"  {prefix}Real {s.name}(unit={_str(s.unit)}{mn}, start={_num(trim.x_si[s.name])}, "
            f"nominal={_num(s.scale)}, fixed=true) {_str(desc)};")
    add("")
    add("  // ---------------------------------------------------------------- outputs")
    for name, unit, desc in OUTPUTS:
        if name not in state_names:
            add(f"  output Real {name}(unit={_str(unit)}) {_str(desc)};")
    add("")
    add("  // ---------------------------------------------------------------- internal variables")
    internal = [
        ("spool_cmd", "1", "commanded spool opening (saturated valve voltage)"),
        ("A_sa", "m2", "metering area supply -> A"),
        ("A_ae", "m2", "metering area A -> exhaust"),
        ("A_sb", "m2", "metering area supply -> B"),
        ("A_be", "m2", "metering area B -> exhaust"),
        ("q_sa", "kg/s", "mass flow supply -> A"),
        ("q_ae", "kg/s", "mass flow A -> exhaust"),
        ("q_sb", "kg/s", "mass flow supply -> B"),
        ("q_be", "kg/s", "mass flow B -> exhaust"),
        ("y_cyl", "m", "distance between the cylinder attachment points, y(beta)"),
        ("r_arm", "m", "moment arm r(beta) = -dy/dbeta"),
        ("V_a", "m3", "volume of chamber A"),
        ("V_b", "m3", "volume of chamber B"),
        ("Vdot_a", "m3/s", "rate of change of V_a"),
        ("Vdot_b", "m3/s", "rate of change of V_b"),
    ]
    if thermal:
        internal += [
            ("H_a", "W", "enthalpy flow into chamber A"),
            ("H_b", "W", "enthalpy flow into chamber B"),
        ]
    if options.thermo == "full":
        internal += [
            ("Q_a", "W", "wall heat flow into chamber A"),
            ("Q_b", "W", "wall heat flow into chamber B"),
        ]
    if options.thermo == "polytropic":
        internal += [
            ("min_a", "kg/s", "mass inflow of chamber A"),
            ("mout_a", "kg/s", "mass outflow of chamber A"),
            ("min_b", "kg/s", "mass inflow of chamber B"),
            ("mout_b", "kg/s", "mass outflow of chamber B"),
        ]
    internal += [
        ("F_friction", "N", "viscous plus tanh-smoothed Coulomb friction"),
        ("F_stop", "N", "end-stop contact force"),
        ("F_piston", "N", "net force on the piston"),
        ("tau_gravity", "N.m", "gravity torque g(beta) of eq. 1"),
    ]
    for name, unit, desc in internal:
        add(f"  Real {name}(unit={_str(unit)}) {_str(desc)};")
    add("")

    # ---------------------------------------------------------------- equations
    add("equation")
    add("  // --- servovalve: spool opening and the four metering edges with underlap")
    add(f"  spool_cmd = {m}_limit(u_valve/valve_u_max, -1, 1);")
    if options.spool_order == 0:
        add("  spool = spool_cmd;")
    elif options.spool_order == 1:
        add("  der(spool) = w_spool*(spool_cmd - spool) \"first-order spool at spool_bandwidth\";")
    else:
        add("  der(spool) = spool_rate;")
        add("  der(spool_rate) = w_spool^2*(spool_cmd - spool) - 2*spool_damping*w_spool*spool_rate "
            "\"second-order spool\";")
    add(f"  A_sa = valve_area_max*{m}_positivePart(spool + valve_underlap) + valve_leak_area;")
    add(f"  A_ae = valve_area_max*{m}_positivePart(-spool + valve_underlap) + valve_leak_area;")
    add(f"  A_sb = valve_area_max*{m}_positivePart(-spool + valve_underlap) + valve_leak_area;")
    add(f"  A_be = valve_area_max*{m}_positivePart(spool + valve_underlap) + valve_leak_area;")
    add("")
    add("  // --- orifice mass flows (choked below Pcr = 0.528, regRoot near r = 1, reverse flow)")
    add(f"  q_sa = {m}_orificeFlow(p_supply, p_a, T_supply, T_a, A_sa, Cf, kappa, C2, Pcr, flow_delta);")
    add(f"  q_ae = {m}_orificeFlow(p_a, p_atm, T_a, T_atm, A_ae, Cf, kappa, C2, Pcr, flow_delta);")
    add(f"  q_sb = {m}_orificeFlow(p_supply, p_b, T_supply, T_b, A_sb, Cf, kappa, C2, Pcr, flow_delta);")
    add(f"  q_be = {m}_orificeFlow(p_b, p_atm, T_b, T_atm, A_be, Cf, kappa, C2, Pcr, flow_delta);")
    add("  mdot_a = q_sa - q_ae;")
    add("  mdot_b = q_sb - q_be;")
    add("")
    add("  // --- kinematics: x_piston = c - y(beta), v_piston = r(beta)*omega")
    add(f"  y_cyl = {m}_cylinderLength(beta, l2, l3, l4, l5);")
    add("  r_arm = (sin(beta)*(l3*l4 - l2*l5) + cos(beta)*(l3*l5 + l2*l4))/y_cyl;")
    add("  x_piston = x_offset - y_cyl;")
    add("  v_piston = r_arm*omega;")
    add("  V_a = A_a*(x_piston + x_dead_a);")
    add("  V_b = A_b*(stroke - x_piston + x_dead_b);")
    add("  Vdot_a = A_a*v_piston;")
    add("  Vdot_b = -A_b*v_piston;")
    add("")
    add(f"  // --- chambers: {_THERMO_TEXT[options.thermo]}")
    pos = f"{m}_positivePart"
    if thermal:
        add(f"  H_a = cp*({pos}(q_sa)*T_supply - {pos}(-q_sa)*T_a + {pos}(-q_ae)*T_atm - {pos}(q_ae)*T_a);")
        add(f"  H_b = cp*({pos}(q_sb)*T_supply - {pos}(-q_sb)*T_b + {pos}(-q_be)*T_atm - {pos}(q_be)*T_b);")
        if options.thermo == "full":
            add("  Q_a = h_wall*(2*A_a + pi*bore_a*V_a/A_a)*(T_wall - T_a);")
            add("  Q_b = h_wall*(2*A_b + pi*bore_b*V_b/A_b)*(T_wall - T_b);")
            qa, qb = "H_a + Q_a", "H_b + Q_b"
        else:
            qa, qb = "H_a", "H_b"
        add(f"  der(p_a) = (kappa - 1)/V_a*({qa}) - kappa*p_a*Vdot_a/V_a;")
        add(f"  der(p_b) = (kappa - 1)/V_b*({qb}) - kappa*p_b*Vdot_b/V_b;")
        add("  der(T_a) = T_a*(der(p_a)/p_a + Vdot_a/V_a - R_gas*T_a*mdot_a/(p_a*V_a));")
        add("  der(T_b) = T_b*(der(p_b)/p_b + Vdot_b/V_b - R_gas*T_b*mdot_b/(p_b*V_b));")
    elif options.thermo == "isothermal":
        add("  T_a = T_supply;")
        add("  T_b = T_supply;")
        add("  der(p_a) = R_gas*T_supply*mdot_a/V_a - p_a*Vdot_a/V_a;")
        add("  der(p_b) = R_gas*T_supply*mdot_b/V_b - p_b*Vdot_b/V_b;")
    else:
        add("  T_a = T_supply;")
        add("  T_b = T_supply;")
        add(f"  min_a = {pos}(q_sa) + {pos}(-q_ae);")
        add(f"  mout_a = {pos}(-q_sa) + {pos}(q_ae);")
        add(f"  min_b = {pos}(q_sb) + {pos}(-q_be);")
        add(f"  mout_b = {pos}(-q_sb) + {pos}(q_be);")
        add("  der(p_a) = R_gas*T_supply/V_a*(alpha_in*min_a - alpha_out*mout_a) - alpha*p_a*Vdot_a/V_a;")
        add("  der(p_b) = R_gas*T_supply/V_b*(alpha_in*min_b - alpha_out*mout_b) - alpha*p_b*Vdot_b/V_b;")
    add("")
    add("  // --- arm, eq. 1: J*beta'' + g(beta) = F*r(beta)")
    add("  force = A_a*p_a - A_b*p_b - (A_a - A_b)*p_atm;")
    add("  dp = p_a - p_b;")
    add("  F_friction = friction_viscous*v_piston + friction_coulomb*tanh(v_piston/friction_v_s);")
    add(f"  F_stop = {m}_endStopForce(x_piston, v_piston, stroke, stop_stiffness, stop_damping);")
    add("  F_piston = force - F_friction + F_stop;")
    add("  tau_gravity = m_arm*g*(l1*cos(beta) - l3*sin(beta));")
    add("  der(beta) = omega;")
    add("  der(omega) = (F_piston*r_arm - tau_gravity)/J;")
    add(_annotation(m, options))
    add(f"end {m};")
    add("")
    text = "\n".join(L)
    # the functions are local classes of the model: call them by their short names
    for fn in _FUNCTIONS:
        text = text.replace(f"{m}_{fn}", fn)
    return text


_FUNCTIONS = ("orificeFlow", "positivePart", "limit", "cylinderLength", "pistonOffset", "endStopForce")


def _annotation(m: str, options: ModelOptions) -> str:
    """``experiment`` (what a tool runs by default: 2 s, rtol 1e-8, output at the plant step
    1/9100 s like the FMUs' DefaultExperiment) and ``Documentation``."""
    info = ("<html><p>Pneumatic servo-actuator arm after Bobrow &amp; Jabbari, <i>Adaptive Pneumatic "
            "Force Actuation and Position Control</i>: a one-degree-of-freedom arm (eq. 1) driven by a "
            "double-acting cylinder through a four-way servovalve with underlap; orifice flows after "
            "Richer &amp; Hurmuzlu (2000), chambers: " + _THERMO_TEXT[options.thermo] +
            f", spool order {options.spool_order}.</p><p>Input: <code>u_valve</code> [V]. Outputs: "
            "arm angle and rate, chamber pressures and temperatures, piston position and velocity, "
            "force, pressure difference, mass flows, spool opening. Every parameter states its unit "
            "and source. Written by pneumo-cosim (models/modelica.py) from models/plant.py; "
            "regenerate with <code>pneumo export-modelica</code>.</p></html>")
    return (f"  annotation(experiment(StartTime=0, StopTime=2, Tolerance=1e-08, Interval={_num(1.0 / 9100.0)}),\n"
            f"    Documentation(info={_str(info)}));")


def write_modelica(params: ParameterSet, path: str | os.PathLike, options: ModelOptions | None = None,
                   model_name: str = "PneumaticArm") -> Path:
    """Write the Modelica model of the plant to ``path`` (atomically) and return the path.

    Parameters
    ----------
    params : ParameterSet
        Parameter values written as the parameters' defaults; the state start values are the trim
        at ``params["beta_mid_counts"]``.
    path : path-like
        Output ``.mo`` file.
    options : ModelOptions, optional
        Thermodynamic mode and spool order; default ``params.options``.
    model_name : str
        Name of the Modelica model (its helper functions are ``<model_name>_<function>``).

    Raises
    ------
    ValueError
        (``ParameterError``, ``TrimError``) for invalid parameters, a bad model name or no trim.
    """
    text = modelica_text(params, options, model_name)
    path = Path(path)
    atomic_write_bytes(path, text.encode("utf-8"))
    return path
