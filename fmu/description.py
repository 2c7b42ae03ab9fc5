"""The variables of the plant FMUs and their ``modelDescription.xml``.

The Co-Simulation descriptions (both FMI versions) are written from one variable table
(:func:`cs_variables`), the Model Exchange one from :func:`me_variables`, all with
:mod:`xml.etree.ElementTree`; the unit definitions (with their SI base units) and the dependencies
come from the model's Jacobian sparsity.
"""
from __future__ import annotations

import datetime as _dt
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from models.parameters import PLANT_PARAMETERS, ParameterSet

from .errors import FmuBuildError
from .settings import (SOURCES, DEFAULT_ATOL, DEFAULT_RTOL, DEFAULT_SOLVER, EXPERIMENT_STEP, EXPERIMENT_TOLERANCE,
                       MODEL_NAME, NUMERIC_CFLAGS, SOLVER_TOL_MAX, SOLVER_TOL_MIN, SOLVERS, num)


#: Lower bounds of the start values by state name: absolute pressures and temperatures are > 0
#: (the model divides by them and takes their logarithms).
_STATE_MIN = {"p_a": 0.0, "p_b": 0.0, "T_a": 0.0, "T_b": 0.0}


def _state_bounds(name: str) -> tuple[float | None, float | None]:
    lo = _STATE_MIN.get(name)
    return (None if lo is None else float(np.nextafter(lo, np.inf))), None


def plant_variables(params: ParameterSet):
    """Model, trim and the variable lists used by all FMU kinds.

    ``pars`` rows: ``(name, unit, description, value, min, max, fixed)`` for the plant parameters
    (:data:`models.parameters.PLANT_PARAMETERS`; the controller settings are not FMU variables);
    ``starts`` rows: ``(name, unit, description, value, min, max)``.
    """
    from models.plant import OUTPUTS, build_plant
    from models.trim import find_trim

    model = build_plant(params.options)
    trim = find_trim(params["beta_mid_counts"], params, model)
    outputs = [(name, unit, desc) for name, unit, desc in OUTPUTS]
    pars = [(p.name, p.unit, f"{p.description} [{p.source}]", params[p.name], *p.fmi_bounds(), p.fixed)
            for p in PLANT_PARAMETERS]
    starts = [(f"{s.name}_start", s.unit, f"start value of the state {s.name} ({s.description}); "
               f"default: trim at beta = {params['beta_mid_counts']:g} counts", trim.x_si[s.name],
               *_state_bounds(s.name))
              for s in model.states]
    return model, trim, outputs, pars, starts


def units_of(*lists) -> list[str]:
    seen = []
    for lst in lists:
        for item in lst:
            if item[1] and item[1] not in seen:
                seen.append(item[1])
    return seen



# SI base-unit exponents (kg, m, s, A, K, mol, cd, rad) of the unit symbols the model uses.
_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_SYMBOLS = {
    "kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "A": {"A": 1}, "K": {"K": 1}, "mol": {"mol": 1},
    "cd": {"cd": 1}, "rad": {"rad": 1}, "1": {},
    "N": {"kg": 1, "m": 1, "s": -2}, "Pa": {"kg": 1, "m": -1, "s": -2}, "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3}, "V": {"kg": 1, "m": 2, "s": -3, "A": -1}, "Hz": {"s": -1},
}


def base_unit(unit: str) -> dict[str, int]:
    """SI exponents of a Modelica-syntax unit string (``"J/(kg.K)"``, ``"W/(m2.K)"``, ``"1/s"``).

    Raises FmuBuildError for a symbol it does not know, so that a new unit in the model cannot
    silently get no BaseUnit."""
    tokens = re.findall(r"[A-Za-z]+-?\d*|1|[./()]", unit.replace(" ", ""))
    if "".join(tokens) != unit.replace(" ", ""):
        raise FmuBuildError(f"unit '{unit}': cannot parse it for the BaseUnit; use Modelica unit syntax")
    pos = 0

    def factor():
        nonlocal pos
        tok = tokens[pos]
        pos += 1
        if tok == "(":
            e = product()
            pos += 1  # ")"
            return e
        m = re.fullmatch(r"([A-Za-z]+)(-?\d*)", tok)
        if tok == "1":
            return {}
        if not m or m.group(1) not in _SYMBOLS:
            raise FmuBuildError(f"unit '{unit}': unknown symbol '{tok}'; add it to fmu.description._SYMBOLS")
        k = int(m.group(2) or 1)
        return {b: e * k for b, e in _SYMBOLS[m.group(1)].items()}

    def product():
        nonlocal pos
        acc = dict(factor())
        while pos < len(tokens) and tokens[pos] in "./":
            op = tokens[pos]
            pos += 1
            f = factor()
            for b, e in f.items():
                acc[b] = acc.get(b, 0) + (e if op == "." else -e)
        return {b: e for b, e in acc.items() if e}

    return product()


def der_unit(unit: str) -> str:
    """Unit of the time derivative of a quantity in ``unit``."""
    if unit in ("1", ""):
        return "1/s"
    if unit.endswith("/s"):
        return unit + "2"
    return f"{unit}/s"


def output_dependencies(model) -> dict:
    """Structural dependencies of the outputs ``y = h(z, u, p)`` from CasADi's Jacobian sparsity.

    Returns ``{"u": [bool per output], "z": [[state indices] per output], "p": [[parameter
    indices] per output]}``: ``u`` says which outputs have direct feedthrough from the valve input.
    """
    import casadi as ca  # here: a run on a built FMU imports no CasADi

    z, u, p, y = model.expr["z"], model.expr["u"], model.expr["p"], model.expr["y"]

    def rows(wrt):
        sp = ca.jacobian(y, wrt).sparsity()
        out: list[list[int]] = [[] for _ in range(y.numel())]
        for r, c in zip(*sp.get_triplet()):
            out[r].append(c)
        return [sorted(set(x)) for x in out]

    return {"u": [bool(r) for r in rows(u)], "z": rows(z), "p": rows(p)}



def co_simulation(root: ET.Element, v: int, ident: str, sources_v2, variable_step: bool,
                  fixed_step: str | None) -> ET.Element:
    """The ``<CoSimulation>`` element of a project FMU (the plant's and the controller's).

    Parameters
    ----------
    root : xml.etree.ElementTree.Element
        The ``fmiModelDescription`` element it is appended to.
    v : int
        FMI version, 2 or 3.
    ident : str
        The model identifier (the binary's name).
    sources_v2 : sequence of str
        The C files listed in FMI 2.0's ``SourceFiles`` (FMI 3.0 lists them in buildDescription.xml).
    variable_step : bool
        ``canHandleVariableCommunicationStepSize``.
    fixed_step : str or None
        FMI 3.0's ``fixedInternalStepSize`` [s] as written, or ``None``: no fixed internal step.
    """
    common = {"modelIdentifier": ident, "canHandleVariableCommunicationStepSize": "true" if variable_step else "false"}
    if v == 2:
        cs = ET.SubElement(root, "CoSimulation", {
            **common, "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
            "canNotUseMemoryManagementFunctions": "true", "canInterpolateInputs": "false",
            "maxOutputDerivativeOrder": "0"})
        files = ET.SubElement(cs, "SourceFiles")
        for f in sources_v2:
            ET.SubElement(files, "File", name=f)
        return cs
    step = {"fixedInternalStep": "false"} if fixed_step is None else {"fixedInternalStepSize": fixed_step}
    return ET.SubElement(root, "CoSimulation", {
        **common, "canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
        "canReturnEarlyAfterIntermediateUpdate": "false", "providesIntermediateUpdate": "false",
        "hasEventMode": "false", "maxOutputDerivativeOrder": "0", **step})


def unit_definitions(units) -> ET.Element:
    """``<UnitDefinitions>`` with the SI base-unit exponents of each unit."""
    ud = ET.Element("UnitDefinitions")
    for u in units:
        exps = base_unit(u)
        ET.SubElement(ET.SubElement(ud, "Unit", name=u), "BaseUnit", {b: str(exps[b]) for b in _BASE if b in exps})
    return ud


def to_xml(root: ET.Element) -> str:
    """An indented XML document with its declaration."""
    ET.indent(root, "  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def default_experiment() -> ET.Element:
    return ET.Element("DefaultExperiment", startTime="0", stopTime="2", tolerance=num(EXPERIMENT_TOLERANCE),
                      stepSize=num(EXPERIMENT_STEP))


@dataclass(frozen=True)
class Var:
    """One row of the CS FMUs' variable table (value references: fmu/c/plant_core.h)."""

    name: str
    vr: int
    causality: str
    variability: str
    description: str
    unit: str
    initial: str | None = None
    start: float | None = None
    min: float | None = None
    max: float | None = None
    role: str = ""  # time, input, output, param, start, solver; ME also state, der
    internal: int | None = None  # ME: the value reference of fmu/c/plant_core.h it stands for
    nominal: float | None = None
    derivative: int | None = None  # ME: value reference of the state this is the derivative of


def cs_variables(model, trim, outputs, pars, starts, solver: str = DEFAULT_SOLVER) -> list[Var]:
    """The variables of the Co-Simulation FMUs, in modelDescription order (``time`` is FMI 3 only)."""
    method = SOLVERS[solver][1]
    rows = [Var("time", 0, "independent", "continuous", "simulation time", "s", role="time"),
            Var("u_valve", 1, "input", "continuous", "servovalve voltage (held constant over each communication step)",
                "V", start=trim.u, role="input")]
    rows += [Var(name, 100 + i, "output", "continuous", d, unit, "calculated", role="output")
             for i, (name, unit, d) in enumerate(outputs)]
    rows += [Var(name, 1000 + i, "parameter", "fixed" if fixed else "tunable", d, unit, "exact", val, lo, hi, "param")
             for i, (name, unit, d, val, lo, hi, fixed) in enumerate(pars)]
    rows += [Var(name, 2000 + i, "parameter", "fixed", d, unit, "exact", val, lo, hi, "start")
             for i, (name, unit, d, val, lo, hi) in enumerate(starts)]
    rows += [Var("solver_rtol", 3000, "parameter", "tunable",
                 f"relative tolerance of the {method} solver on the scaled states", "1", "exact", DEFAULT_RTOL,
                 SOLVER_TOL_MIN, SOLVER_TOL_MAX, "solver"),
             Var("solver_atol", 3001, "parameter", "tunable",
                 f"absolute tolerance of the {method} solver on the scaled states "
                 "(pressures in 1e5 Pa, temperatures in 300 K)", "1", "exact", DEFAULT_ATOL,
                 SOLVER_TOL_MIN, SOLVER_TOL_MAX, "solver")]
    return rows


def model_variables(root: ET.Element, v: int, table) -> ET.Element:
    """The ``<ModelVariables>`` of ``table`` (Float64 variables) appended to ``root``: FMI 2.0
    ``ScalarVariable`` + ``Real`` for ``v = 2``, FMI 3.0 ``Float64`` elements otherwise (the plant's
    and the controller's FMUs)."""
    mv = ET.SubElement(root, "ModelVariables")
    for var in table:
        if v == 2:
            ET.SubElement(ET.SubElement(mv, "ScalarVariable", _var_attrs(var)), "Real", _type_attrs(var))
        else:
            ET.SubElement(mv, "Float64", {**_var_attrs(var), **_type_attrs(var)})
    return mv


def _type_attrs(var: Var) -> dict[str, str]:
    a = {"unit": var.unit}
    for key in ("start", "min", "max", "nominal"):
        if getattr(var, key) is not None:
            a[key] = num(getattr(var, key))
    return a


def _var_attrs(var: Var) -> dict[str, str]:
    a = {"name": var.name, "valueReference": str(var.vr), "causality": var.causality, "variability": var.variability}
    if var.derivative is not None:
        a["derivative"] = str(var.derivative)
    if var.initial:
        a["initial"] = var.initial
    if var.description:
        a["description"] = var.description
    return a


def cs_model_description(v: int, ident: str, guid: str, model, trim, outputs, pars, starts,
                         solver: str = DEFAULT_SOLVER) -> str:
    """modelDescription.xml of the FMI 2.0 (``v = 2``) or 3.0 Co-Simulation FMU."""
    table = cs_variables(model, trim, outputs, pars, starts, solver)
    if v == 2:
        table = [r for r in table if r.role != "time"]  # FMI 2 has no independent variable in the list
    units = units_of([("u", "V")], outputs, pars, starts, [("tol", "1")], [("t", "s")])
    if v == 2:
        units = [u for u in units if u != "s"] + ["s"]
    desc = ("Pneumatic servo-actuator arm after Bobrow & Jabbari: CasADi-generated model, "
            f"{SOLVERS[solver][1]} integration with error control in each communication step")
    deps = output_dependencies(model)
    head = {"fmiVersion": "2.0" if v == 2 else "3.0", "modelName": MODEL_NAME,
            "guid" if v == 2 else "instantiationToken": guid, "description": desc,
            "generationTool": "pneumo-cosim fmu.build",
            "generationDateAndTime": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "variableNamingConvention": "structured"}
    if v == 2:
        head["numberOfEventIndicators"] = "0"
    root = ET.Element("fmiModelDescription", head)
    co_simulation(root, v, ident, SOURCES[2], variable_step=True, fixed_step=None)
    root.append(unit_definitions(units))
    ET.SubElement(ET.SubElement(root, "LogCategories"), "Category", name="logStatusError")
    root.append(default_experiment())
    model_variables(root, v, table)
    # FMI 2 refers to variables by their 1-based index in ModelVariables, FMI 3 by value reference
    ref = {r.vr: str(k + 1 if v == 2 else r.vr) for k, r in enumerate(table)}
    by_role: dict[str, list[int]] = {}
    for r in table:
        by_role.setdefault(r.role, []).append(r.vr)
    u_vr, p_vr, x_vr = by_role["input"][0], by_role["param"], by_role["start"]
    ms = ET.SubElement(root, "ModelStructure")
    outs = ET.SubElement(ms, "Outputs") if v == 2 else ms
    inits = ET.SubElement(ms, "InitialUnknowns") if v == 2 else ms
    key = "index" if v == 2 else "valueReference"
    # Outputs: the knowns of a CS FMU in step mode are its inputs; "" = no direct feedthrough.
    for i, o in enumerate(by_role["output"]):
        ET.SubElement(outs, "Unknown" if v == 2 else "Output", {key: ref[o], "dependencies": ref[u_vr] if deps["u"][i] else ""})
    # InitialUnknowns: the knowns are the input and the parameters with initial="exact"
    # (the state start values and the plant parameters the outputs depend on).
    for i, o in enumerate(by_role["output"]):
        d = ([u_vr] if deps["u"][i] else []) + [p_vr[j] for j in deps["p"][i]] + [x_vr[j] for j in deps["z"][i]]
        ET.SubElement(inits, "Unknown" if v == 2 else "InitialUnknown",
                      {key: ref[o], "dependencies": " ".join(sorted((ref[x] for x in d), key=int))})
    return to_xml(root)


def build_description(ident: str, sources: list[str]) -> str:
    """sources/buildDescription.xml of an FMI 3.0 FMU."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    files = ET.SubElement(ET.SubElement(root, "BuildConfiguration", modelIdentifier=ident), "SourceFileSet",
                          language="C99", compilerOptions=" ".join(NUMERIC_CFLAGS))
    for f in sources:
        ET.SubElement(files, "SourceFile", name=f)
    return to_xml(root)


#: FMI 3.0's value reference of the independent variable in the Model Exchange FMU (CasADi's
#: exporter gave it this one; kept so that the FMU's variables did not move, issue 22)
ME_TIME_VR = 4294967295


def me_variables(model, trim, outputs, pars, starts) -> list[Var]:
    """The variables of the Model Exchange FMU in modelDescription order, with the value references
    the FMU had when CasADi's exporter wrote it (parameters from 1, the ``<state>_start``
    parameters, ``u_valve``, the states, then each derivative and each further output followed by
    the number of CasADi's internal copy, which is no variable any more), and the internal value
    references of fmu/c/plant_core.h they stand for."""
    out_desc = {n: (un, d) for n, un, d in outputs}
    out_index = {n: i for i, (n, _, _) in enumerate(outputs)}
    rows = [Var("time", ME_TIME_VR, "independent", "continuous", "simulation time", "s", role="time", internal=0)]
    vr = 1
    for i, (name, unit, d, val, lo, hi, fixed) in enumerate(pars):
        rows.append(Var(name, vr, "parameter", "fixed" if fixed else "tunable", d, unit, "exact", val, lo, hi,
                        "param", 1000 + i))
        vr += 1
    for i, (name, unit, d, val, lo, hi) in enumerate(starts):
        rows.append(Var(name, vr, "parameter", "fixed", d, unit, "exact", val, lo, hi, "start", 2000 + i))
        vr += 1
    rows.append(Var("u_valve", vr, "input", "continuous", "servovalve voltage", "V", start=trim.u, role="input",
                    internal=1))
    vr += 1
    state_vr = {}
    for i, s in enumerate(model.states):
        un, d = out_desc.get(s.name, (s.unit, s.description))
        nominal = None if float(s.scale) == 1.0 else float(s.scale)
        rows.append(Var(s.name, vr, "output", "continuous", d, un, "calculated", role="state", internal=5000 + i,
                        nominal=nominal))
        state_vr[s.name] = vr
        vr += 1
    for i, s in enumerate(model.states):
        rows.append(Var(f"der({s.name})", vr, "local", "continuous", "",
                        der_unit(s.unit), "calculated", role="der", internal=4000 + i, derivative=state_vr[s.name]))
        vr += 2
    for name, un, d in outputs:
        if name in state_vr:
            continue
        rows.append(Var(name, vr, "output", "continuous", d, un, "calculated", role="output",
                        internal=100 + out_index[name]))
        vr += 2
    return rows


def _me_dependencies(model, variables):
    """(derivative and output value reference -> the state and input value references it depends
    on in continuous-time mode, value reference -> the knowns it depends on in initialisation
    mode), from the model's Jacobian sparsity."""
    z, u, p = model.expr["z"], model.expr["u"], model.expr["p"]
    from models.parameters import PAPER_PARAMETERS

    by_role: dict[str, list] = {}
    for v in variables:
        by_role.setdefault(v.role, []).append(v)
    state_vr = [v.vr for v in by_role["state"]]
    start_vr = [v.vr for v in by_role["start"]]
    (u_vr,) = [v.vr for v in by_role["input"]]
    par_vr = {v.name: v.vr for v in by_role["param"]}
    p_vr = [par_vr.get(q.name) for q in PAPER_PARAMETERS]

    import casadi as ca  # here: a run on a built FMU imports no CasADi

    def cols(expr, wrt):
        sp = ca.jacobian(expr, wrt).sparsity()
        out: list[set[int]] = [set() for _ in range(expr.numel())]
        for r, c in zip(*sp.get_triplet()):
            out[r].add(c)
        return out

    def deps(expr, knowns_x):
        zs, us, ps = cols(expr, z), cols(expr, u), cols(expr, p)
        run = [sorted(state_vr[j] for j in zs[r]) + ([u_vr] if us[r] else []) for r in range(expr.numel())]
        init = [sorted([knowns_x[j] for j in zs[r]] + ([u_vr] if us[r] else []) +
                       [p_vr[j] for j in ps[r] if p_vr[j] is not None]) for r in range(expr.numel())]
        return run, init

    y_run, y_init = deps(model.expr["y"], start_vr)
    d_run, d_init = deps(model.expr["zdot"], start_vr)
    run, init = {}, {}
    out_row = {n: i for i, n in enumerate(model.output_names)}
    for v in by_role["state"]:
        run[v.vr] = [v.vr]
        init[v.vr] = [start_vr[state_vr.index(v.vr)]]
    for i, v in enumerate(by_role["der"]):
        run[v.vr], init[v.vr] = d_run[i], d_init[i]
    for v in by_role["output"]:
        run[v.vr], init[v.vr] = y_run[out_row[v.name]], y_init[out_row[v.name]]
    return run, init


def me_model_description(ident: str, guid: str, model, trim, outputs, pars, starts) -> str:
    """modelDescription.xml of the FMI 3.0 Model Exchange FMU (fmu/c/fmi3_functions.c built with
    PLANT_INTERFACE_ME)."""
    table = me_variables(model, trim, outputs, pars, starts)
    units = units_of([("u", "V")], outputs, pars, starts, [(v.name, v.unit) for v in table if v.role == "der"],
                     [("t", "s")])
    head = {"fmiVersion": "3.0", "modelName": ident, "instantiationToken": guid,
            "description": "Pneumatic servo-actuator arm after Bobrow & Jabbari: CasADi-generated model "
                           "equations, states in SI",
            "generationTool": "pneumo-cosim fmu.build",
            "generationDateAndTime": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "variableNamingConvention": "structured"}
    root = ET.Element("fmiModelDescription", head)
    ET.SubElement(root, "ModelExchange", {
        "modelIdentifier": ident, "canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": "true", "providesAdjointDerivatives": "true"})
    root.append(unit_definitions(units))
    ET.SubElement(ET.SubElement(root, "LogCategories"), "Category", name="logStatusError")
    root.append(default_experiment())
    mv = ET.SubElement(root, "ModelVariables")
    for var in table:
        a = {**_var_attrs(var), **_type_attrs(var)}
        if var.role in ("der", "time"):
            del a["causality"]  # local (the default), independent is set below
            if var.role == "time":
                a["causality"] = "independent"
                a.pop("initial", None)
        ET.SubElement(mv, "Float64", a)
    run, init = _me_dependencies(model, table)
    ms = ET.SubElement(root, "ModelStructure")
    for kind, role in (("Output", ("state", "output")), ("ContinuousStateDerivative", ("der",))):
        for var in (v for v in table if v.role in role):
            ET.SubElement(ms, kind, valueReference=str(var.vr), dependencies=" ".join(map(str, run[var.vr])))
    for var in sorted((v for v in table if v.role in ("state", "output", "der")), key=lambda v: v.vr):
        ET.SubElement(ms, "InitialUnknown", valueReference=str(var.vr), dependencies=" ".join(map(str, init[var.vr])))
    return to_xml(root)
