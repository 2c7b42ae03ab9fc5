"""The closed loop of a scenario as an SSP 1.0 system (``pneumo export-ssp``), and back (``pneumo run
system.ssp``).

The archive holds ``SystemStructure.ssd`` with two components, ``plant`` (``resources/plant.fmu``:
the built-in plant FMU, or any FMU with the input ``u_valve`` [V] and the outputs ``beta`` [rad]
and ``dp`` [Pa]) and ``ctrl`` (``resources/ctrl.fmu``, :mod:`cosim.controller_fmu`), the connections
``plant.beta -> ctrl.beta``, ``plant.dp -> ctrl.dp``, ``ctrl.u_valve -> plant.u_valve``, and one
parameter set with the start values of both (``plant.<name>``, ``ctrl.<name>``), bound to the
system. ``resources/scenario.toml`` keeps what an SSD cannot say (duration, events of the plant,
recording, limits): :func:`scenario_from_ssp` reads it back with the parameter set's values on top,
and the project's master runs the SSP's plant FMU with the controller the ctrl FMU holds (the
same numbers, tests/test_controller_fmu.py).
"""
from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from .scenario import Scenario, scenario_from_dict

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
PLANT_FMU = "resources/plant.fmu"
CTRL_FMU = "resources/ctrl.fmu"
SCENARIO = "resources/scenario.toml"
#: (start element, connector, end element, connector)
CONNECTIONS = [("plant", "beta", "ctrl", "beta"), ("plant", "dp", "ctrl", "dp"), ("ctrl", "u_valve", "plant", "u_valve")]
#: the ctrl FMU's parameters and the scenario keys they come from (cosim.controller_fmu.controller_spec)
CTRL_KEYS = {"kp": "analog.kp", "dp_gain": "analog.dp_gain", "v_sat": "analog.v_sat", "u_limit": "controller.u_limit",
             "switch_time": "controller.switch_time", "lead_K": "controller.lead.K", "lead_z0": "controller.lead.z0",
             "lead_p0": "controller.lead.p0", "reference_nominal": "reference.nominal",
             "control_rate": "rates.control_hz", "forgetting": "controller.forgetting", "P0": "controller.P0",
             "dead_zone": "controller.dead_zone", "cov_max": "controller.cov_max"}


def _q(ns: str, tag: str) -> str:
    return f"{{{NS[ns]}}}{tag}"


def _plain(doc):
    """``doc`` without ``None`` values (TOML has no null)."""
    if isinstance(doc, dict):
        return {k: _plain(v) for k, v in doc.items() if v is not None}
    if isinstance(doc, (list, tuple)):
        return [_plain(v) for v in doc]
    return doc


def _plant_start(sc: Scenario) -> tuple[Path, dict, dict]:
    """(plant FMU, its start values by name, its variables' units) as the master sets them up."""
    from fmpy import read_model_description

    from .master import Master

    m = Master(sc).setup()
    try:
        if sc.plant.kind == "builtin":
            from fmu.build import build_fmu
            from models.parameters import ParameterSet

            v, kind = sc.plant.builtin_interface
            path = build_fmu(v, kind, ParameterSet.paper().with_overrides(None, **sc.plant.options))
        else:
            assert sc.plant.fmu is not None  # a plant of kind 'fmu' has its path (scenario checks)
            path = Path(sc.plant.fmu)
        values = {**m.fmu_parameters(), **m.start_values}
    finally:
        m.close()
    units = {v.name: v.unit for v in read_model_description(str(path), validate=False).modelVariables}
    return Path(path), values, units


def export_ssp(sc: Scenario, out, fmi_version: int | None = None) -> Path:
    """Write the SSP of ``sc`` to ``out`` (``.ssp``); the ctrl FMU has the plant FMU's FMI version
    unless ``fmi_version`` is given.

    Raises
    ------
    ValueError
        A plant that is no FMU (``casadi``), a plant without the mapped names of the coupling, or
        what the controller FMU cannot hold.
    """
    import tomli_w
    from fmpy import read_model_description

    from common.atomic import atomic_write_bytes

    from .controller_fmu import build_controller, controller_spec

    out = Path(out)
    if out.suffix != ".ssp":
        raise ValueError(f"output file '{out}' must end in .ssp")
    if sc.plant.kind == "casadi":
        raise ValueError("plant.kind = 'casadi': an SSP needs the plant as an FMU; use plant.kind = 'builtin'")
    mp = sc.plant.mapping
    if (mp.input, mp.input_kind, mp.beta, mp.beta_unit, mp.dp) != ("u_valve", "valve", "beta", "rad", "dp"):
        raise ValueError("plant.mapping: the SSP connects the plant's u_valve [V] (valve input), beta [rad] and "
                         "dp [Pa]; give a plant with these names (the default mapping)")
    if sc.plant.inputs:
        raise ValueError("plant.inputs: an SSP of two components has no time-table inputs; remove them")
    for ev in sc.events:
        for key in ev.set:
            if key in ("plant.parameters.kp", "plant.parameters.dp_command_gain"):
                raise ValueError(f"events: {key} changes the analog loop during the run, which the SSP's plant "
                                 "cannot carry; remove the event")
    spec = controller_spec(sc)
    plant_fmu, plant_values, plant_units = _plant_start(sc)
    v = fmi_version or int(read_model_description(str(plant_fmu), validate=False).fmiVersion[0])
    ctrl_fmu = build_controller(sc, v)
    ctrl_values = {name: val for name, _, _, val, _, _, _ in spec.parameters()}
    ctrl_units = {name: unit for name, unit, *_ in spec.parameters()}
    ssd = _ssd(sc, plant_values, plant_units, ctrl_values, ctrl_units)
    with tempfile.TemporaryDirectory(prefix="pneumo_ssp_") as tmp:
        arch = Path(tmp) / "system.ssp"
        with zipfile.ZipFile(arch, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("SystemStructure.ssd", ssd)
            zf.write(plant_fmu, PLANT_FMU)
            zf.write(ctrl_fmu, CTRL_FMU)
            zf.writestr(SCENARIO, tomli_w.dumps(_plain(sc.model_dump())))
        atomic_write_bytes(out, arch.read_bytes())
    return out


def _ssd(sc: Scenario, plant_values: dict, plant_units: dict, ctrl_values: dict, ctrl_units: dict) -> str:
    for k, v in NS.items():
        ET.register_namespace(k, v)
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": sc.name})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": sc.name, "description": sc.description or sc.name})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    io = {"plant": [("u_valve", "input", "V"), ("beta", "output", "rad"), ("dp", "output", "Pa")],
          "ctrl": [("beta", "input", "rad"), ("dp", "input", "Pa"), ("u_valve", "output", "V")]}
    for name, source in (("plant", PLANT_FMU), ("ctrl", CTRL_FMU)):
        comp = ET.SubElement(elements, _q("ssd", "Component"),
                             {"name": name, "type": "application/x-fmu-sharedlibrary", "source": source})
        conns = ET.SubElement(comp, _q("ssd", "Connectors"))
        for cname, kind, _unit in io[name]:
            ET.SubElement(ET.SubElement(conns, _q("ssd", "Connector"), {"name": cname, "kind": kind}), _q("ssc", "Real"))
    connections = ET.SubElement(system, _q("ssd", "Connections"))
    for a, ca, b, cb in CONNECTIONS:
        ET.SubElement(connections, _q("ssd", "Connection"),
                      {"startElement": a, "startConnector": ca, "endElement": b, "endConnector": cb})
    # TSystem's order: ParameterBindings before Elements and Connections
    bindings = ET.Element(_q("ssd", "ParameterBindings"))
    system.insert(0, bindings)
    binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
    pset = ET.SubElement(ET.SubElement(binding, _q("ssd", "ParameterValues")), _q("ssv", "ParameterSet"),
                         {"version": "1.0", "name": "start values"})
    params = ET.SubElement(pset, _q("ssv", "Parameters"))
    for who, values in (("plant", plant_values), ("ctrl", ctrl_values)):
        for name, val in values.items():
            par = ET.SubElement(params, _q("ssv", "Parameter"), {"name": f"{who}.{name}"})
            ET.SubElement(par, _q("ssv", "Real"), {"value": repr(float(val))})
    ET.SubElement(root, _q("ssd", "DefaultExperiment"), {"startTime": "0.0", "stopTime": repr(float(sc.duration))})
    ET.indent(root, "  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _set_key(doc: dict, dotted: str, value) -> None:
    *path, last = dotted.split(".")
    d = doc
    for p in path:
        d = d.setdefault(p, {})
    d[last] = value


def scenario_from_ssp(path, workdir) -> Scenario:
    """The scenario an SSP of :func:`export_ssp` describes, with its plant FMU extracted into
    ``workdir`` and the parameter set's values in place of the exported ones.

    Raises
    ------
    ValueError
        Not such an SSP (components, connections, the scenario resource), or its ctrl FMU is not the
        controller of its scenario (then the master could not stand in for it).
    """
    from fmpy import read_model_description
    from fmpy.ssp.ssd import read_ssd

    from models.tomlfile import read_toml

    from .controller_fmu import controller_token

    path = Path(path)
    try:
        ssd = read_ssd(str(path))
    except Exception as exc:  # noqa: BLE001 - fmpy raises plain Exceptions for schema errors
        raise ValueError(f"'{path}' is no readable SSP ({' '.join(str(exc).split())[:300]})") from None
    comps = {c.name: c for c in ssd.system.elements}
    if set(comps) != {"plant", "ctrl"}:
        raise ValueError(f"'{path}': the system has the components {sorted(comps)}; pneumo runs systems of "
                         "'plant' and 'ctrl' (pneumo export-ssp)")
    have = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    if have != set(CONNECTIONS):
        want = ", ".join(f"{a}.{x} -> {b}.{y}" for a, x, b, y in CONNECTIONS)
        raise ValueError(f"'{path}': the connections must be exactly {want}")
    workdir = Path(workdir)
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        for c in comps.values():
            if c.source not in names:
                raise ValueError(f"'{path}': component {c.name}'s FMU '{c.source}' is not in the archive")
        if SCENARIO not in names:
            raise ValueError(f"'{path}' has no {SCENARIO}: write it with 'pneumo export-ssp'")
        zf.extract(comps["plant"].source, workdir)
        zf.extract(comps["ctrl"].source, workdir)
        zf.extract(SCENARIO, workdir)
    doc = read_toml(workdir / SCENARIO, ValueError, "the SSP's scenario")
    original = scenario_from_dict(doc, origin=f"{path}:{SCENARIO}")
    values = {}
    for b in ssd.system.parameterBindings:
        for ps in b.parameterValues:
            for p in ps.parameters:
                values[p.name] = float(p.value)
    ctrl_md = read_model_description(str(workdir / comps["ctrl"].source), validate=False)
    v = int(ctrl_md.fmiVersion[0])
    token = ctrl_md.instantiationToken if v == 3 else ctrl_md.guid
    if token != controller_token(original, v):
        raise ValueError(f"'{path}': its ctrl FMU is not the controller FMU of its scenario ({SCENARIO}); "
                         "the master runs that controller itself: export the SSP again with 'pneumo export-ssp'")
    doc = original.model_dump()
    if original.plant.kind == "builtin":
        from models.parameters import ParameterSet
        from models.trim import stroke_range_counts

        params = ParameterSet.paper().with_overrides(original.plant.parameters, **original.plant.options)
        doc["plant"]["stroke_counts"] = original.plant.stroke_counts or list(stroke_range_counts(params))
        doc["limits"]["p_max"] = original.limits.p_max or 1.2 * params["p_supply"]
        lead = _lead_of(original, params)
        doc["controller"]["lead"].update(K=lead[0], z0=lead[1], p0=lead[2])
        doc["analog"]["kp"] = original.analog.kp or params["kp"]
        doc["analog"]["dp_gain"] = original.analog.dp_gain or params["dp_command_gain"]
    doc["plant"].update(kind="fmu", fmu=str((workdir / comps["plant"].source).resolve()), fmi_version=None,
                        options={}, parameters={}, start={})
    for name, val in values.items():
        comp, _, var = name.partition(".")
        if comp == "plant":
            doc["plant"]["start"][var] = val
        elif comp == "ctrl" and var in CTRL_KEYS:
            _set_key(doc, CTRL_KEYS[var], None if var == "cov_max" and val == 0.0 else val)
    return scenario_from_dict(_plain(doc), origin=str(path))


def _lead_of(sc: Scenario, params) -> tuple[float, float, float]:
    from .controllers import make_lead

    lead = make_lead(sc, params, {})
    return lead.K, lead.z0, lead.p0
