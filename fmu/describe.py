"""Pure inspection of an FMU's model description (nothing is loaded or run).

``describe(path_or_md)`` returns a plain dict (JSON-ready) with the FMI version, the interfaces the
FMU offers and their capability flags, the numbers of continuous states and event indicators, the
default experiment and every variable (name, value reference, causality, variability, type, shape,
unit, start, min/max, nominal, description). ``suggest_mapping(desc)`` proposes the
``[plant.mapping]`` of a scenario and ``mapping_toml(desc)`` writes it as a TOML snippet;
``format_text(desc)`` is the human-readable table of ``pneumo fmu info``.

Capabilities are read from the raw ``<ModelExchange>`` / ``<CoSimulation>`` elements when a path is
given: FMPy 0.3 does not parse every FMI 3.0 attribute (``providesDirectionalDerivatives`` with an
``s`` is dropped), so ``fmu_capabilities(path)`` reads them itself. With a ``ModelDescription``
object only the attributes FMPy kept are available.
"""
from __future__ import annotations

import os
import re
import sys
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Collection
from pathlib import Path

from .errors import CorruptFmuError, MissingModelDescriptionError, NotAnFmuError

__all__ = ["describe", "suggest_mapping", "mapping_toml", "format_text", "fmu_capabilities",
           "provides_directional_derivatives"]

REAL_TYPES = ("Real", "Float64", "Float32")

# capability flags reported for every interface (FMI 2 and 3 spellings; both are normalised below)
_CAPS = ["needsExecutionTool", "canBeInstantiatedOnlyOncePerProcess", "canGetAndSetFMUstate",
         "canSerializeFMUstate", "providesDirectionalDerivative", "providesAdjointDerivatives",
         "providesPerElementDependencies", "canNotUseMemoryManagementFunctions",
         "needsCompletedIntegratorStep", "completedIntegratorStepNotNeeded", "providesEvaluateDiscreteStates",
         "canHandleVariableCommunicationStepSize", "canInterpolateInputs", "maxOutputDerivativeOrder",
         "fixedInternalStepSize", "providesIntermediateUpdate", "mightReturnEarlyFromDoStep",
         "canReturnEarlyAfterIntermediateUpdate", "hasEventMode", "canRunAsynchronuously"]
# FMI 3.0 spellings -> the names used in the result (FMI 2.0's)
_ALIASES = {"canGetAndSetFMUState": "canGetAndSetFMUstate", "canSerializeFMUState": "canSerializeFMUstate",
            "providesDirectionalDerivatives": "providesDirectionalDerivative"}
_CS_ONLY = {"canHandleVariableCommunicationStepSize", "canInterpolateInputs", "maxOutputDerivativeOrder",
            "fixedInternalStepSize", "providesIntermediateUpdate", "mightReturnEarlyFromDoStep",
            "canReturnEarlyAfterIntermediateUpdate", "hasEventMode", "canRunAsynchronuously"}
_ME_ONLY = {"needsCompletedIntegratorStep", "completedIntegratorStepNotNeeded"}


# ---------------------------------------------------------------------------------------------
# reading


def _check_path(path: Path) -> None:
    if not path.exists():
        raise NotAnFmuError(f"FMU file '{path}' does not exist; check the path")
    if path.is_dir():
        if not (path / "modelDescription.xml").exists():
            raise MissingModelDescriptionError(f"directory '{path}' holds no modelDescription.xml")
        return
    if path.suffix.lower() == ".xml":
        return
    if not zipfile.is_zipfile(path):
        raise NotAnFmuError(f"'{path}' is not an FMU: it is not a ZIP archive; pass a .fmu file")
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
    except Exception as exc:
        raise CorruptFmuError(f"FMU '{path}' is a corrupt ZIP archive ({exc})") from None
    if "modelDescription.xml" not in names:
        raise MissingModelDescriptionError(
            f"FMU '{path}' has no modelDescription.xml at the archive root; it is not a valid FMU")


def archive_warnings(path: Path) -> list[str]:
    """One sentence per unsafe member of an FMU archive (:func:`fmu.archive.unsafe_members`): the
    traversal entries that make ``run`` / ``fmu simulate`` refuse the FMU, and symbolic links."""
    from .archive import unsafe_members

    if path.is_dir() or path.suffix.lower() == ".xml":
        return []
    with zipfile.ZipFile(path) as zf:
        bad = unsafe_members(zf.infolist())
    return [f"archive member '{n}' is an absolute path or has '..': it would be written outside the "
            "extraction folder, so the FMU is refused when it is run (rebuild it with relative paths)"
            if why == "traversal" else
            f"archive member '{n}' is a symbolic link: extracted as a plain file holding its target, never followed"
            for n, why in bad]


def _raw_xml(path: Path) -> bytes:
    if path.is_dir():
        return (path / "modelDescription.xml").read_bytes()
    if path.suffix.lower() == ".xml":
        return path.read_bytes()
    with zipfile.ZipFile(path) as zf:
        return zf.read("modelDescription.xml")


def _read_md(path: Path, validate: bool = False):
    from fmpy import read_model_description

    try:
        return read_model_description(str(path), validate=validate)
    except Exception as exc:
        lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()]
        detail = "; ".join(lines[:3]) or type(exc).__name__
        raise CorruptFmuError(f"FMU '{path}' has an invalid modelDescription.xml: {detail}") from None


def _convert(value: str):
    low = value.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(value)
    except ValueError:
        pass
    try:
        return float(value)
    except ValueError:
        return value


def fmu_capabilities(path) -> dict:
    """``{"cs": {...}, "me": {...}}`` (only the offered interfaces) from the raw XML of ``path``.

    Every attribute of the interface element is returned (FMI 3.0 spellings mapped to FMI 2.0's,
    e.g. ``providesDirectionalDerivatives`` -> ``providesDirectionalDerivative``), with the
    declared flags of :data:`_CAPS` defaulting to False.
    """
    path = Path(path)
    _check_path(path)
    try:
        root = ET.fromstring(_raw_xml(path))
    except ET.ParseError as exc:
        raise CorruptFmuError(f"FMU '{path}' has an unreadable modelDescription.xml: {exc}") from None
    out = {}
    for tag, key in (("CoSimulation", "cs"), ("ModelExchange", "me"), ("ScheduledExecution", "se")):
        el = root.find(tag)
        if el is None:
            continue
        d: dict[str, object] = {"modelIdentifier": el.get("modelIdentifier")}
        for c in _CAPS:
            if (key != "cs" and c in _CS_ONLY) or (key != "me" and c in _ME_ONLY):
                continue
            d[c] = 0 if c == "maxOutputDerivativeOrder" else (None if c == "fixedInternalStepSize" else False)
        for a, v in el.attrib.items():
            if a == "modelIdentifier":
                continue
            d[_ALIASES.get(a, a)] = _convert(v)
        out[key] = d
    return out


def _caps_from_md(md) -> dict:
    out = {}
    for key, iface in (("cs", md.coSimulation), ("me", md.modelExchange)):
        if iface is None:
            continue
        d = {"modelIdentifier": iface.modelIdentifier}
        for c in _CAPS:
            if hasattr(iface, c):
                d[c] = getattr(iface, c)
        out[key] = d
    return out


def provides_directional_derivatives(plant_or_path, kind: str = "me") -> bool:
    """Whether the FMU declares directional derivatives for interface ``kind`` (FMI 2 or 3 name)."""
    path = plant_or_path
    md = None
    if not isinstance(plant_or_path, (str, os.PathLike)):
        md = getattr(plant_or_path, "md", None)
        path = getattr(plant_or_path, "path", None) or (getattr(plant_or_path, "info", {}) or {}).get("path")
    caps = None
    if path is not None:
        try:
            caps = fmu_capabilities(path)
        except (ValueError, OSError):
            caps = None
    if caps is None and md is not None:
        caps = _caps_from_md(md)
    return bool((caps or {}).get(kind, {}).get("providesDirectionalDerivative", False))


# ---------------------------------------------------------------------------------------------
# variables


def _num_or_none(x):
    if x is None:
        return None
    try:
        return float(x)
    except (TypeError, ValueError):
        return x


def _start(v):
    s = v.start
    if s is None:
        return None
    if isinstance(s, (int, float, bool)):
        return s
    text = str(s).strip()
    shaped = bool(v.dimensions)
    if v.type in REAL_TYPES or v.type.startswith(("Int", "UInt")) or v.type in ("Integer", "Enumeration"):
        parts = text.split()
        try:
            vals = [int(p) if v.type not in REAL_TYPES else float(p) for p in parts]
        except ValueError:
            return text
        return vals if shaped or len(vals) > 1 else (vals[0] if vals else None)
    if v.type == "Boolean":
        vals = [p in ("true", "1") for p in text.split()]
        return vals if shaped or len(vals) > 1 else vals[0]
    return text


def _variable(v, state_of: Collection[str]) -> dict:
    unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
    shape: list[int | str] = []   # a size, or the name of the structural parameter giving it
    for d in v.dimensions or []:
        if d.start is not None:
            shape.append(int(d.start))
        else:
            ref = d.variable
            shape.append(ref.name if ref is not None else f"vr{d.valueReference}")
    nominal = v.nominal if v.nominal is not None else (v.declaredType.nominal if v.declaredType is not None else None)
    vmin = v.min if v.min is not None else (v.declaredType.min if v.declaredType is not None else None)
    vmax = v.max if v.max is not None else (v.declaredType.max if v.declaredType is not None else None)
    return {
        "name": v.name,
        "value_reference": int(v.valueReference),
        "causality": v.causality or "local",
        "variability": v.variability,
        "initial": v.initial,
        "type": v.type,
        "shape": shape,
        "size": _size(v),
        "unit": unit or "",
        "start": _start(v),
        "min": _num_or_none(vmin),
        "max": _num_or_none(vmax),
        "nominal": _num_or_none(nominal),
        "description": v.description or "",
        "derivative_of": v.derivative.name if getattr(v, "derivative", None) is not None else None,
        "state": v.name in state_of,
    }


def _size(v) -> int:
    n = 1
    for s in (getattr(v, "shape", None) or ()):
        n *= int(s)
    return n


# ---------------------------------------------------------------------------------------------
# describe


def describe(path_or_md, validate: bool = False) -> dict:
    """Everything ``pneumo fmu info`` shows, as plain Python types (see the module docstring)."""
    path, warnings = None, []
    if isinstance(path_or_md, (str, os.PathLike)):
        path = Path(path_or_md)
        _check_path(path)
        warnings = archive_warnings(path)
        md = _read_md(path, validate)
        caps = fmu_capabilities(path)
    else:
        md = path_or_md
        caps = _caps_from_md(md)
    version = md.fmiVersion or "?"
    major = 2 if version.startswith("2") else (3 if version.startswith("3") else None)
    states = []
    for d in md.derivatives:
        dv = d.variable
        st = getattr(dv, "derivative", None)
        states.append(st.name if st is not None else dv.name)
    state_set = set(states)
    variables = [_variable(v, state_set) for v in md.modelVariables]
    if major == 3:
        nz = len(md.eventIndicators)
        nx = sum(_size(d.variable.derivative) if getattr(d.variable, "derivative", None) is not None else 1
                 for d in md.derivatives)
    else:
        nz = int(md.numberOfEventIndicators or 0)
        nx = int(md.numberOfContinuousStates or len(states))
    de = md.defaultExperiment
    default_experiment = None
    if de is not None:
        default_experiment = {k: _num_or_none(getattr(de, a)) for k, a in
                              (("start_time", "startTime"), ("stop_time", "stopTime"),
                               ("tolerance", "tolerance"), ("step_size", "stepSize"))}
    counts: dict[str, int] = {}
    for v in variables:
        counts[v["causality"]] = counts.get(v["causality"], 0) + 1
    return {
        "path": str(path) if path is not None else None,
        "fmi_version": version,
        "fmi_major": major,
        "model_name": md.modelName,
        "description": md.description or "",
        "generation_tool": md.generationTool or "",
        "instantiation_token": md.guid,
        "variable_naming_convention": md.variableNamingConvention,
        "interfaces": caps,
        "number_of_continuous_states": nx,
        "number_of_event_indicators": nz,
        "state_names": states,
        "default_experiment": default_experiment,
        "counts": counts,
        "variables": variables,
        "warnings": warnings,
    }


# ---------------------------------------------------------------------------------------------
# mapping suggestion

_BETA_NAMES = re.compile(r"(^|[._\[])(beta|angle|theta|phi|pos|position|q|x)($|[._\]])", re.I)
_BETA_WORDS = re.compile(r"beta|angle|theta|phi|position", re.I)
_INPUT_WORDS = re.compile(r"valve|volt|command|cmd|u_|^u$|^u\d|input|servo", re.I)
_DP_NAMES = re.compile(r"^(dp|delta_?p|p_?diff|dpressure|pressure_?diff(erence)?)$", re.I)


def _real(v) -> bool:
    return v["type"] in REAL_TYPES


def _leaf(name: str) -> str:
    return name.rsplit(".", 1)[-1]


def suggest_mapping(desc: dict) -> dict:
    """A suggested ``[plant.mapping]`` for the FMU described by ``desc`` (see ``describe``).

    * ``input``: the real input with unit V or a name like valve/voltage/command, else the first
      real input;
    * ``beta``: a real output named like beta/angle/theta/phi/position with unit rad, else one
      with such a name, else one in rad, else the first real output; ``beta_unit`` is "rad" unless
      the output is in counts;
    * ``dp``: an output named dp/delta_p/... or described as a pressure difference (unit Pa);
      ``p_a``/``p_b``: outputs named p_a/p_b (or pa/pb, p1/p2) in Pa;
    * ``input_kind``: "valve" if a ``dp`` output exists (the master closes the pressure loop on
      it), else "command".

    Missing names are ``None`` (write them as ``""`` in TOML, which the master reads as "none").
    """
    vs = [v for v in desc["variables"] if _real(v)]
    inputs = [v for v in vs if v["causality"] == "input"]
    outputs = [v for v in vs if v["causality"] == "output"]
    reasons = {}

    inp = next((v for v in inputs if v["unit"] == "V"), None)
    if inp is not None:
        reasons["input"] = "real input in V"
    else:
        inp = next((v for v in inputs if _INPUT_WORDS.search(_leaf(v["name"]))), None)
        if inp is not None:
            reasons["input"] = "name looks like a valve/command input"
        elif inputs:
            inp = inputs[0]
            reasons["input"] = "first real input"

    def beta_name(v):
        return bool(_BETA_WORDS.search(_leaf(v["name"])) or _BETA_NAMES.search(_leaf(v["name"])))

    beta = next((v for v in outputs if beta_name(v) and v["unit"] == "rad"), None)
    if beta is not None:
        reasons["beta"] = "angle-like name, unit rad"
    else:
        beta = next((v for v in outputs if _BETA_WORDS.search(_leaf(v["name"]))), None)
        if beta is not None:
            reasons["beta"] = "angle-like name"
        else:
            beta = next((v for v in outputs if v["unit"] == "rad"), None)
            if beta is not None:
                reasons["beta"] = "first output in rad"
            elif outputs:
                beta = outputs[0]
                reasons["beta"] = "first real output"

    dp = next((v for v in outputs if _DP_NAMES.match(_leaf(v["name"]))), None)
    if dp is None:
        dp = next((v for v in outputs if v["unit"] == "Pa" and re.search(r"differ|delta", v["description"], re.I)), None)
    if dp is not None:
        reasons["dp"] = "pressure-difference output"

    def find(pats):
        for pat in pats:
            for v in outputs:
                if re.fullmatch(pat, _leaf(v["name"]), re.I) and v["unit"] in ("Pa", "bar", ""):
                    return v["name"]
        return None

    p_a = find([r"p_?a", r"p_?1", r"pressure_?a"])
    p_b = find([r"p_?b", r"p_?2", r"pressure_?b"])
    unit = (beta or {}).get("unit", "")
    beta_unit = "counts" if unit.lower() in ("counts", "count", "1/counts") else "rad"
    def signal(v, key):
        # an array maps element by element (the master drives and reads scalars)
        if v is None:
            return None
        if v["shape"]:
            reasons[key] = reasons.get(key, "") + f"; its first element (shape {'x'.join(map(str, v['shape']))})"
            return f"{v['name']}[{','.join('1' for _ in v['shape'])}]"
        return v["name"]

    return {
        "input": signal(inp, "input"),
        "input_kind": "valve" if dp is not None else "command",
        "beta": signal(beta, "beta"),
        "beta_unit": beta_unit,
        "dp": dp["name"] if dp else None,
        "p_a": p_a,
        "p_b": p_b,
        "reasons": reasons,
    }


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def mapping_toml(desc: dict, mapping: dict | None = None, fmu_path: str | None = None) -> str:
    """The suggested ``[plant]`` and ``[plant.mapping]`` tables, ready to paste into a scenario."""
    m = mapping or suggest_mapping(desc)
    ifaces = desc.get("interfaces") or {}
    kind = "cs" if "cs" in ifaces else "me"
    lines = ["[plant]", 'kind = "fmu"',
             f"fmu = {_toml_str(fmu_path or desc.get('path') or 'plant.fmu')}",
             f'fmu_kind = "{kind}"            # offers: {", ".join(k for k in ifaces if k in ("cs", "me")) or "none"}']
    if desc.get("fmi_major") in (2, 3):
        lines.append(f"fmi_version = {desc['fmi_major']}")
    lines += ["", "[plant.mapping]"]
    for key in ("input", "input_kind", "beta", "beta_unit", "dp", "p_a", "p_b"):
        val = m.get(key)
        note = m.get("reasons", {}).get(key)
        if val is None:
            text = f'{key} = ""'
            lines.append(text + " " * max(1, 28 - len(text)) + "# none found (\"\" = not mapped)")
        else:
            text = f"{key} = {_toml_str(val)}"
            lines.append(text + (" " * max(1, 28 - len(text)) + f"# {note}" if note else ""))
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# text


_TINY = 5e-324                  # the smallest positive double: a "> 0" bound written as a number
_HUGE = sys.float_info.max


def _fmt_range(lo, hi) -> str:
    """A variable's min/max as a reader wants it: FMI's defaults (none, +-DBL_MAX, +-inf) left out,
    the smallest positive double as '> 0'."""
    lo = None if lo is None or (isinstance(lo, (int, float)) and lo <= -_HUGE) else lo
    hi = None if hi is None or (isinstance(hi, (int, float)) and hi >= _HUGE) else hi
    if lo is not None and hi is not None:
        return f"[{_fmt_val(lo)}, {_fmt_val(hi)}]"
    if lo is not None:
        return "> 0" if lo == _TINY else f">= {_fmt_val(lo)}"
    if hi is not None:
        return f"<= {_fmt_val(hi)}"
    return ""


def _fmt_val(x) -> str:
    if x is None:
        return ""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return f"{x:.6g}"
    if isinstance(x, list):
        inner = ", ".join(_fmt_val(v) for v in x[:6])
        return "[" + inner + (", ..." if len(x) > 6 else "") + "]"
    return str(x)


def format_text(desc: dict, mapping: bool = True) -> str:
    """The human-readable description (``pneumo fmu info``)."""
    out = []
    out.append(f"FMU            {desc.get('path') or desc['model_name']}")
    out += [f"warning        {w}" for w in desc.get("warnings", [])]
    out.append(f"model          {desc['model_name']}" + (f"  ({desc['description']})" if desc['description'] else ""))
    out.append(f"FMI version    {desc['fmi_version']}" + (f"   generated by {desc['generation_tool']}"
                                                           if desc['generation_tool'] else ""))
    names = {"cs": "Co-Simulation", "me": "Model Exchange", "se": "Scheduled Execution"}
    for k, caps in desc["interfaces"].items():
        flags = [c for c, v in caps.items() if c != "modelIdentifier" and v is True]
        extra = [f"{c}={v}" for c, v in caps.items() if c != "modelIdentifier" and not isinstance(v, bool) and v not in (None, 0)]
        out.append(f"{names.get(k, k):14s} modelIdentifier={caps['modelIdentifier']}")
        out.append("               " + (", ".join(flags + extra) if flags or extra else "(no optional capabilities)"))
    if not desc["interfaces"]:
        out.append("interfaces     none declared")
    out.append(f"states         {desc['number_of_continuous_states']}"
               + (f" ({', '.join(desc['state_names'])})" if desc['state_names'] else ""))
    out.append(f"event indic.   {desc['number_of_event_indicators']}")
    de = desc.get("default_experiment")
    if de:
        out.append("default exp.   " + ", ".join(f"{k}={_fmt_val(v)}" for k, v in de.items() if v is not None))
    else:
        out.append("default exp.   none")
    out.append("")
    order = ["input", "output", "parameter", "structuralParameter", "calculatedParameter", "local", "independent"]
    groups: dict[str, list] = {}
    for v in desc["variables"]:
        groups.setdefault(v["causality"], []).append(v)
    for caus in sorted(groups, key=lambda c: order.index(c) if c in order else len(order)):
        vs = groups[caus]
        out.append(f"{caus} ({len(vs)})")
        w = max(len(v["name"]) for v in vs)
        w = min(max(w, 4), 32)
        out.append(f"  {'name':{w}s} {'vr':>6s} {'type':8s} {'variab.':10s} {'shape':10s} {'unit':9s} "
                   f"{'start':>14s}  min/max  description")
        for v in vs:
            shape = "x".join(str(s) for s in v["shape"]) if v["shape"] else ""
            mm = _fmt_range(v["min"], v["max"])
            desc_text = v["description"]
            if v["derivative_of"]:
                desc_text = (f"d/dt {v['derivative_of']}" + (f"; {desc_text}" if desc_text else ""))
            if len(desc_text) > 60:
                desc_text = desc_text[:57] + "..."
            out.append(f"  {v['name']:{w}s} {v['value_reference']:6d} {v['type']:8s} {str(v['variability']):10s} "
                       f"{shape:10s} {v['unit']:9s} {_fmt_val(v['start']):>14s}  {mm}  {desc_text}".rstrip())
        out.append("")
    if mapping:
        out.append("Suggested mapping (paste into a scenario):")
        out.append(mapping_toml(desc).rstrip())
    return "\n".join(out) + "\n"
