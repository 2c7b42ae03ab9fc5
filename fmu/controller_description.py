"""The variables of the controller FMU and its ``modelDescription.xml`` (FMI 2.0 and 3.0
Co-Simulation), written with :mod:`xml.etree.ElementTree` like :mod:`fmu.description`.

Value references: ``fmu/c/controller/controller_model.h``.
"""
from __future__ import annotations

import datetime as _dt
import math
import xml.etree.ElementTree as ET

from .controller_spec import ControllerFmuSpec
from .description import Var, co_simulation, model_variables, to_xml, unit_definitions
from .settings import num

#: units of the controller FMU's variables and their SI base-unit exponents (counts are numbers)
_UNITS = {"s": None, "rad": None, "Pa": None, "V": None, "Hz": None, "1": None, "V/Pa": None, "Pa/V": None}


def controller_variables(spec: ControllerFmuSpec) -> list[Var]:
    """The variables in modelDescription order (``time`` is FMI 3 only)."""
    rows = [Var("time", 0, "independent", "continuous", "simulation time", "s", role="time"),
            Var("beta", 1, "input", "continuous", "arm angle from the plant; sampled by the encoder at the controller "
                "instants t_j = j / control_rate", "rad", start=spec.beta_start, role="input"),
            Var("dp", 2, "input", "continuous", "pressure difference p_a - p_b from the plant, for the analog "
                "pressure loop (eq. 8) at every communication point", "Pa", start=0.0, role="input"),
            Var("u_valve", 100, "output", "continuous", "valve voltage sat(kp (dp_gain u_dac - dp), v_sat) (eq. 8); "
                "direct feedthrough from dp (and from beta at the controller instants)", "V", "calculated",
                role="output"),
            Var("u_dac", 101, "output", "discrete", "D/A voltage, held from each controller instant to the next", "V",
                "calculated", role="output"),
            Var("counts", 102, "output", "discrete", "encoder reading of beta at the last controller instant "
                "[counts]", "1", "calculated", role="output"),
            Var("reference_counts", 103, "output", "discrete", "reference y_d at the last controller instant "
                "[counts]", "1", "calculated", role="output"),
            Var("u_controller", 104, "output", "discrete", "controller output before the delay and the D/A "
                "converter (eq. 12)", "V", "calculated", role="output")]
    for i, (name, unit, desc, val, lo, hi, fixed) in enumerate(spec.parameters()):
        rows.append(Var(name, 1000 + i, "parameter", "fixed" if fixed else "tunable", desc, unit, "exact", val,
                        lo if math.isfinite(lo) else None, hi if math.isfinite(hi) else None, "param"))
    return rows


def controller_model_description(v: int, ident: str, guid: str, spec: ControllerFmuSpec) -> str:
    """modelDescription.xml of the FMI 2.0 (``v = 2``) or 3.0 Co-Simulation controller FMU."""
    table = controller_variables(spec)
    if v == 2:
        table = [r for r in table if r.role != "time"]
    units = [u for u in _UNITS if any(r.unit == u for r in table)]
    head = {"fmiVersion": "2.0" if v == 2 else "3.0", "modelName": f"pneumo_controller_{spec.name}",
            "guid" if v == 2 else "instantiationToken": guid,
            "description": f"Digital position controller of the scenario '{spec.name}' ({spec.kind}) after Bobrow & "
                           "Jabbari, with the encoder and D/A quantisers and the analog pressure loop (eq. 8)",
            "generationTool": "pneumo-cosim fmu.controller_build",
            "generationDateAndTime": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "variableNamingConvention": "structured"}
    if v == 2:
        head["numberOfEventIndicators"] = "0"
    root = ET.Element("fmiModelDescription", head)
    hf = num(spec.fine_step)
    # the step is the fine step (several within one controller period are accepted: controller_model.c)
    co_simulation(root, v, ident, CONTROLLER_SOURCES[2], variable_step=False, fixed_step=hf)
    root.append(unit_definitions(units))
    ET.SubElement(ET.SubElement(root, "LogCategories"), "Category", name="logStatusError")
    ET.SubElement(root, "DefaultExperiment", startTime="0", stopTime=num(spec.duration), stepSize=hf)
    model_variables(root, v, table)
    ref = {r.vr: str(k + 1 if v == 2 else r.vr) for k, r in enumerate(table)}
    key = "index" if v == 2 else "valueReference"
    ms = ET.SubElement(root, "ModelStructure")
    outs = ET.SubElement(ms, "Outputs") if v == 2 else ms
    outputs = [r for r in table if r.role == "output"]
    for r in outputs:
        deps = [1, 2] if r.name == "u_valve" else [1]
        ET.SubElement(outs, "Unknown" if v == 2 else "Output", {key: ref[r.vr], "dependencies": " ".join(ref[d] for d in deps)})
    inits = ET.SubElement(ms, "InitialUnknowns") if v == 2 else ms
    for r in outputs:  # no dependencies attribute: on all knowns (inputs and parameters)
        ET.SubElement(inits, "Unknown" if v == 2 else "InitialUnknown", {key: ref[r.vr]})
    return to_xml(root)


#: the C sources of the controller FMU: the FMI shim of its version, the shared instance module, the
#: controller's model file, the controller's compiled core (controller/c/controller_core.c) and its
#: prediction-error estimator (controller/c/pem.c)
CONTROLLER_SOURCES = {v: [f"fmi{v}_functions.c", "fmi_instance.c", "controller_model.c", "controller_core.c", "pem.c"]
                      for v in (2, 3)}


def controller_build_description(ident: str, numeric_flags) -> str:
    """sources/buildDescription.xml of the FMI 3.0 controller FMU (its numeric flags)."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    files = ET.SubElement(ET.SubElement(root, "BuildConfiguration", modelIdentifier=ident), "SourceFileSet",
                          language="C99", compilerOptions=" ".join(numeric_flags))
    for f in CONTROLLER_SOURCES[3]:
        ET.SubElement(files, "SourceFile", name=f)
    return to_xml(root)
