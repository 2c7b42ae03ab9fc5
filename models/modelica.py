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

The text is the template ``models/templates/PneumaticArm.mo.in`` (:data:`TEMPLATE`), filled with
the parameters, states, outputs and the equations of the selected options.
"""
from __future__ import annotations

import math
import os
import re
import string
from pathlib import Path

from common.atomic import atomic_write_bytes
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


#: The model text with ``${...}`` placeholders (string.Template); a placeholder alone on a line
#: is a block of lines (see :func:`_fill`).
TEMPLATE = Path(__file__).resolve().parent / "templates" / "PneumaticArm.mo.in"

_SPOOL_EQUATIONS = {
    0: ["  spool = spool_cmd;"],
    1: ['  der(spool) = w_spool*(spool_cmd - spool) "first-order spool at spool_bandwidth";'],
    2: ["  der(spool) = spool_rate;",
        '  der(spool_rate) = w_spool^2*(spool_cmd - spool) - 2*spool_damping*w_spool*spool_rate "second-order spool";'],
}

#: Chamber equations by thermodynamic mode (pp = positivePart).
_ENERGY = ["  H_a = cp*(pp(q_sa)*T_supply - pp(-q_sa)*T_a + pp(-q_ae)*T_atm - pp(q_ae)*T_a);",
           "  H_b = cp*(pp(q_sb)*T_supply - pp(-q_sb)*T_b + pp(-q_be)*T_atm - pp(q_be)*T_b);"]
_ENERGY_END = ["  der(p_a) = (kappa - 1)/V_a*({qa}) - kappa*p_a*Vdot_a/V_a;",
               "  der(p_b) = (kappa - 1)/V_b*({qb}) - kappa*p_b*Vdot_b/V_b;",
               "  der(T_a) = T_a*(der(p_a)/p_a + Vdot_a/V_a - R_gas*T_a*mdot_a/(p_a*V_a));",
               "  der(T_b) = T_b*(der(p_b)/p_b + Vdot_b/V_b - R_gas*T_b*mdot_b/(p_b*V_b));"]
_CHAMBER_EQUATIONS = {
    "full": _ENERGY + ["  Q_a = h_wall*(2*A_a + pi*bore_a*V_a/A_a)*(T_wall - T_a);",
                       "  Q_b = h_wall*(2*A_b + pi*bore_b*V_b/A_b)*(T_wall - T_b);"]
    + [x.format(qa="H_a + Q_a", qb="H_b + Q_b") for x in _ENERGY_END],
    "adiabatic": _ENERGY + [x.format(qa="H_a", qb="H_b") for x in _ENERGY_END],
    "isothermal": ["  T_a = T_supply;", "  T_b = T_supply;",
                   "  der(p_a) = R_gas*T_supply*mdot_a/V_a - p_a*Vdot_a/V_a;",
                   "  der(p_b) = R_gas*T_supply*mdot_b/V_b - p_b*Vdot_b/V_b;"],
    "polytropic": ["  T_a = T_supply;", "  T_b = T_supply;",
                   "  min_a = pp(q_sa) + pp(-q_ae);", "  mout_a = pp(-q_sa) + pp(q_ae);",
                   "  min_b = pp(q_sb) + pp(-q_be);", "  mout_b = pp(-q_sb) + pp(q_be);",
                   "  der(p_a) = R_gas*T_supply/V_a*(alpha_in*min_a - alpha_out*mout_a) - alpha*p_a*Vdot_a/V_a;",
                   "  der(p_b) = R_gas*T_supply/V_b*(alpha_in*min_b - alpha_out*mout_b) - alpha*p_b*Vdot_b/V_b;"],
}

#: Internal variables: (name, unit, description, thermodynamic modes that have it or None for all).
_INTERNAL = [
    ("spool_cmd", "1", "commanded spool opening (saturated valve voltage)", None),
    ("A_sa", "m2", "metering area supply -> A", None),
    ("A_ae", "m2", "metering area A -> exhaust", None),
    ("A_sb", "m2", "metering area supply -> B", None),
    ("A_be", "m2", "metering area B -> exhaust", None),
    ("q_sa", "kg/s", "mass flow supply -> A", None),
    ("q_ae", "kg/s", "mass flow A -> exhaust", None),
    ("q_sb", "kg/s", "mass flow supply -> B", None),
    ("q_be", "kg/s", "mass flow B -> exhaust", None),
    ("y_cyl", "m", "distance between the cylinder attachment points, y(beta)", None),
    ("r_arm", "m", "moment arm r(beta) = -dy/dbeta", None),
    ("V_a", "m3", "volume of chamber A", None),
    ("V_b", "m3", "volume of chamber B", None),
    ("Vdot_a", "m3/s", "rate of change of V_a", None),
    ("Vdot_b", "m3/s", "rate of change of V_b", None),
    ("H_a", "W", "enthalpy flow into chamber A", ("full", "adiabatic")),
    ("H_b", "W", "enthalpy flow into chamber B", ("full", "adiabatic")),
    ("Q_a", "W", "wall heat flow into chamber A", ("full",)),
    ("Q_b", "W", "wall heat flow into chamber B", ("full",)),
    ("min_a", "kg/s", "mass inflow of chamber A", ("polytropic",)),
    ("mout_a", "kg/s", "mass outflow of chamber A", ("polytropic",)),
    ("min_b", "kg/s", "mass inflow of chamber B", ("polytropic",)),
    ("mout_b", "kg/s", "mass outflow of chamber B", ("polytropic",)),
    ("F_friction", "N", "viscous plus tanh-smoothed Coulomb friction with the optional Stribeck peak", None),
    ("F_stop", "N", "end-stop contact force", None),
    ("F_piston", "N", "net force on the piston", None),
    ("tau_gravity", "N.m", "gravity torque g(beta) of eq. 1", None),
]

_POLYTROPIC = (("alpha_in", "inflow"), ("alpha_out", "outflow"), ("alpha", "the volume change"))


def _fill(template: str, blocks: dict[str, list[str]], values: dict[str, str]) -> str:
    """``template`` with each line that is only ``${name}`` of ``blocks`` replaced by those lines
    (none for an empty block) and the ``${name}`` of ``values`` substituted in the others."""
    out: list[str] = []
    for line in template.splitlines(keepends=True):
        key = line.strip()
        if key.startswith("${") and key.endswith("}") and key[2:-1] in blocks:
            out.extend(x + "\n" for x in blocks[key[2:-1]])
        else:
            out.append(string.Template(line).substitute(values))
    return "".join(out)


def modelica_text(params: ParameterSet, options: ModelOptions | None = None,
                  model_name: str = "PneumaticArm") -> str:
    """The Modelica source of the plant for ``params`` and ``options`` (default ``params.options``),
    from the template :data:`TEMPLATE`."""
    options = options or params.options
    if not isinstance(model_name, str) or not _IDENT.match(model_name):
        raise ValueError(
            f"model name {model_name!r} is not a valid identifier (letters and digits, single "
            "underscores between them)"
        )
    params.validate()
    model = build_plant(options)
    trim = find_trim(params["beta_mid_counts"], params, model=model)
    thermo, order = options.thermo, options.spool_order

    pars = []
    for p in PLANT_PARAMETERS:
        if p.name in _SPOOL_PARAMETERS and order < _SPOOL_PARAMETERS[p.name]:
            continue   # the equations of this spool order do not use it
        lo, hi = p.fmi_bounds()
        rng = (f", min={_num(lo)}" if lo is not None else "") + (f", max={_num(hi)}" if hi is not None else "")
        pars.append(f"  parameter Real {p.name}(unit={_str(p.unit)}{rng}) = {_num(params[p.name])} "
                    f"{_str(f'{p.description} ({p.source})')};")
    if thermo == "polytropic":
        pars.append("  // polytropic exponents (structural options, ModelOptions)")
        pars += [f'  parameter Real {name}(unit="1") = {_num(getattr(options, name))} '
                 f'"polytropic exponent of {what} (Richer & Hurmuzlu 2000, eq. 22)";' for name, what in _POLYTROPIC]
    derived = []
    if thermo in ("full", "adiabatic"):
        derived.append('  final parameter Real cp(unit="J/(kg.K)") = kappa*R_gas/(kappa - 1) '
                       '"specific heat at constant pressure";')
    if thermo == "full":
        derived += ['  final parameter Real bore_a(unit="m") = sqrt(4*A_a/pi) "bore on the A side";',
                    '  final parameter Real bore_b(unit="m") = sqrt(4*A_b/pi) "bore on the B side";']
    if order >= 1:
        derived.append('  final parameter Real w_spool(unit="rad/s") = 2*pi*spool_bandwidth "spool natural frequency";')

    out_desc = {name: (unit, desc) for name, unit, desc in OUTPUTS}
    states = []
    for s in state_list(options):
        prefix = "output " if s.name in out_desc else ""
        desc = out_desc[s.name][1] if s.name in out_desc else s.description
        mn = f", min={_STATE_MIN[s.name]}" if s.name in _STATE_MIN else ""
        states.append(f"  {prefix}Real {s.name}(unit={_str(s.unit)}{mn}, start={_num(trim.x_si[s.name])}, "
                      f"nominal={_num(s.scale)}, fixed=true) {_str(desc)};")
    state_names = {s.name for s in state_list(options)}
    blocks = {
        "parameters": pars, "derived": derived, "states": states,
        "outputs": [f"  output Real {name}(unit={_str(unit)}) {_str(desc)};"
                    for name, unit, desc in OUTPUTS if name not in state_names],
        "internal": [f"  Real {name}(unit={_str(unit)}) {_str(desc)};"
                     for name, unit, desc, modes in _INTERNAL if modes is None or thermo in modes],
        "spool_equations": _SPOOL_EQUATIONS[order],
        "chamber_equations": [x.replace("pp(", "positivePart(") for x in _CHAMBER_EQUATIONS[thermo]],
    }
    values = {"m": model_name, "thermo": thermo, "thermo_text": _THERMO_TEXT[thermo], "spool_order": str(order),
              "u_start": _num(trim.u), "beta_mid_counts": _num(params["beta_mid_counts"]),
              "interval": _num(1.0 / 9100.0)}
    return _fill(TEMPLATE.read_text(encoding="utf-8"), blocks, values)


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
