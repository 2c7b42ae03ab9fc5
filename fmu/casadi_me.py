"""The FMI 3.0 Model Exchange FMU through CasADi's exporter (``DaeBuilder.export_fmu``), and the
post-processing of what it writes (see :mod:`fmu.build`): legal structured names, unit
definitions, the FMU-state capability and its implementation, event indicators that do not fail,
the ``<state>_start`` parameters applied in ``fmi3ExitInitializationMode``, the declared nominals
and the checks that refuse misuse like the Co-Simulation FMUs.

``export_fmu`` writes into the current directory and has no option for another one; so that the
build never changes the process's working directory, it runs in a child process started in the
export directory (``python -m fmu.casadi_me``).
"""
from __future__ import annotations

import json
import os
import pickle
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import casadi as ca

from models.parameters import PAPER_PARAMETERS, ParameterSet

from .ccode import compile_shared, fmi_headers_dir, with_glibc_compat
from .description import der_unit, plant_variables, unit_definitions, units_of
from .errors import FmuBuildError
from .settings import BIG, C_DIR, EXPERIMENT_STEP, EXPERIMENT_TOLERANCE, GLIBC_COMPAT, NUMERIC_CFLAGS, PLATFORM_DIR, num
from .settings import SHARED_LIB_EXT

_ROOT = Path(__file__).resolve().parent.parent


def me_dae(ident: str, params: ParameterSet) -> ca.DaeBuilder:
    """The plant as a CasADi DaeBuilder named ``ident``, with the FMU's variables."""
    from models.plant import plant_equations

    model, trim, outputs, pars, starts = plant_variables(params)
    dae = ca.DaeBuilder(ident)
    P = {}
    for name, unit, d, val, lo, hi, fixed in pars:
        attrs = {"start": float(val), "unit": unit, "description": d}
        if lo is not None:
            attrs["min"] = float(lo)
        if hi is not None:
            attrs["max"] = float(hi)
        P[name] = dae.add(name, "parameter", "fixed" if fixed else "tunable", attrs)
    for (name, unit, d, val, lo, hi), s in zip(starts, model.states):
        attrs = {"start": float(val), "unit": unit, "description": d}
        if lo is not None:
            attrs["min"] = float(lo)
        dae.add(name, "parameter", "fixed", attrs)
    u = dae.add("u_valve", "input", {"start": float(trim.u), "unit": "V", "description": "servovalve voltage"})
    out_desc = {n: (un, d) for n, un, d in outputs}
    x = {}
    for s in model.states:
        un, d = out_desc.get(s.name, (s.unit, s.description))
        x[s.name] = dae.add(s.name, "output", {"start": float(trim.x_si[s.name]), "unit": un,
                                               "nominal": float(s.scale), "description": d})
    # only the plant parameters exist here: an equation using a controller setting fails (KeyError)
    xdot, outs = plant_equations(x, u, P, model.options)
    for s in model.states:
        dae.eq(dae.der(x[s.name]), xdot[s.name])
    for name, un, d in outputs:
        if name in x:
            continue
        y = dae.add(name, "output", {"unit": un, "description": d})
        dae.eq(y, outs[name])
    return dae


def _export(ident: str, params: ParameterSet, work: Path) -> dict[str, str]:
    """CasADi's export of the plant into ``work``: local file name -> path in the archive."""
    (work / "params.pickle").write_bytes(pickle.dumps(params))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(_ROOT), os.environ.get("PYTHONPATH", "")]))
    res = subprocess.run([sys.executable, "-m", "fmu.casadi_me", ident, "params.pickle"], cwd=work, env=env,
                         capture_output=True, text=True)
    if res.returncode != 0:
        lines = (res.stderr.strip() or "no message").splitlines()
        raise FmuBuildError(f"CasADi's FMU exporter failed: {lines[-1]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def build_me3(ident: str, guid: str, params: ParameterSet, tmp: Path) -> Path:
    """Write the files of the Model Exchange FMU under ``tmp/fmu`` (compiled) and return that root."""
    model, trim, outputs, pars, starts = plant_variables(params)
    work = tmp / "export"
    work.mkdir()
    files = _export(ident, params, work)
    root = tmp / "fmu"
    for local, arc in files.items():
        dest = root / arc
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(work / local, dest)
    md_path = root / "modelDescription.xml"
    xml = md_path.read_text()
    md = ET.fromstring(xml.encode())
    token = md.get("instantiationToken")
    variables = list(md.find("ModelVariables"))
    vr_of = {e.get("name"): int(e.get("valueReference")) for e in variables}
    state_vrs = [vr_of[s.name] for s in model.states]
    start_vrs = [vr_of[f"{s.name}_start"] for s in model.states]
    bounds = {r[0]: (r[4], r[5]) for r in pars}
    bounds.update({r[0]: (r[4], r[5]) for r in starts})
    wrap = root / "sources" / f"{ident}_wrap.c"
    wrap.write_text(patch_casadi_wrapper(wrap.read_text(), state_vrs, start_vrs,
                                          [float(s.scale) for s in model.states],
                                          guard=(token, variables, bounds)))
    gen = root / "sources" / f"{ident}.c"
    gen.write_text(with_glibc_compat(gen.read_text()))
    shutil.copy2(C_DIR / GLIBC_COMPAT, root / "sources" / GLIBC_COMPAT)
    exact = {r[0]: r[3] for r in pars + starts}
    exact["u_valve"] = trim.u
    exact.update({s.name: trim.x_si[s.name] for s in model.states})
    der_units = {f"der({s.name})": der_unit(s.unit) for s in model.states}
    units = units_of([("u", "V")], outputs, pars, starts, [(n, un) for n, un in der_units.items()], [("t", "s")])
    md_path.write_text(patch_casadi_xml(xml, units, dict(zip(state_vrs, start_vrs)), exact, der_units,
                                         me_initial_dependencies(model, vr_of)))
    _record_compiler_options(root / "sources" / "buildDescription.xml")
    csrc = sorted((root / "sources").glob("*.c"))
    binp = root / "binaries" / PLATFORM_DIR[3]
    binp.mkdir(parents=True, exist_ok=True)
    compile_shared(csrc, [root / "sources", fmi_headers_dir()], binp / f"{ident}{SHARED_LIB_EXT}")
    return root


def _record_compiler_options(path: Path) -> None:
    """Add the flags that change the numbers to CasADi's buildDescription.xml (compilerOptions of
    each SourceFileSet, as fmu/description.py writes them for the CS FMUs)."""
    if not path.exists():
        raise FmuBuildError(f"CasADi's FMU export wrote no {path.name} (its layout changed)")
    tree = ET.parse(path)
    sets = list(tree.getroot().iter("SourceFileSet"))
    if not sets:
        raise FmuBuildError(f"{path.name} from CasADi has no SourceFileSet (its layout changed)")
    for s in sets:
        s.set("compilerOptions", " ".join(NUMERIC_CFLAGS))
    path.write_bytes(ET.tostring(tree.getroot(), encoding="UTF-8", xml_declaration=True))


def me_initial_dependencies(model, vr_of: dict) -> dict[int, list[int]]:
    """InitialUnknown value reference -> the knowns it depends on in initialisation mode: the
    input, the plant parameters and the ``<state>_start`` parameters (the states themselves are
    unknowns there, computed from their start values), from the model's Jacobian sparsity."""
    z, u, p = model.expr["z"], model.expr["u"], model.expr["p"]
    pnames = [q.name for q in PAPER_PARAMETERS]
    start_vr = [vr_of[f"{s.name}_start"] for s in model.states]

    def rows(expr):
        out = []
        for r in range(expr.numel()):
            e = expr[r]
            d = [vr_of["u_valve"]] if ca.depends_on(e, u) else []
            d += [vr_of[pnames[i]] for i in range(p.numel()) if ca.depends_on(e, p[i])]
            d += [start_vr[i] for i in range(z.numel()) if ca.depends_on(e, z[i])]
            out.append(sorted(d))
        return out

    deps = {}
    for s, sv in zip(model.states, start_vr):
        deps[vr_of[s.name]] = [sv]
    for name, d in zip(model.output_names, rows(model.expr["y"])):
        if name not in deps:
            deps[vr_of[name]] = d
    for s, d in zip(model.states, rows(model.expr["zdot"])):
        deps[vr_of[f"der({s.name})"]] = d
    return deps


def _replace_once(text: str, old: str, new: str, what: str) -> str:
    if text.count(old) != 1:
        raise FmuBuildError(f"cannot patch CasADi's FMU wrapper ({what}): the generated code changed; "
                            f"casadi {ca.__version__} is expected to be 3.8.x")
    return text.replace(old, new)


# Kinds of variable in the ME guard table (pn_kind[vr]) and what fmi3SetFloat64 allows for them.
_K_OTHER, _K_TUNABLE, _K_FIXED, _K_INPUT = 0, 1, 2, 3


def _me_guard_code(token: str, variables, bounds: dict) -> str:
    """C tables and checks that make CasADi's ME wrapper refuse misuse like the CS FMUs do."""
    n = max(int(e.get("valueReference")) for e in variables if e.get("causality") != "independent") + 1
    kind, lo, hi, names = [_K_OTHER] * n, [-BIG] * n, [BIG] * n, ["?"] * n
    for e in variables:
        vr = int(e.get("valueReference"))
        if vr >= n:
            continue
        name, caus, var = e.get("name"), e.get("causality"), e.get("variability")
        names[vr] = name
        if caus == "parameter":
            kind[vr] = _K_FIXED if var == "fixed" else _K_TUNABLE
            b = bounds.get(name, (None, None))
            lo[vr] = -BIG if b[0] is None else b[0]
            hi[vr] = BIG if b[1] is None else b[1]
        elif caus == "input":
            kind[vr] = _K_INPUT
    arr = lambda v: ", ".join(num(x) for x in v)  # noqa: E731
    return f"""
/* ---- patched by pneumo-cosim: refuse misuse with fmi3Error and a logged message ---------- */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#define PN_NVR {n}
#define PN_TOKEN "{token}"
#define PN_VR_P_SUPPLY {[int(e.get("valueReference")) for e in variables if e.get("name") == "p_supply"][0]}
#define PN_VR_P_ATM {[int(e.get("valueReference")) for e in variables if e.get("name") == "p_atm"][0]}
/* 0 other (calculated: never settable), 1 tunable parameter, 2 fixed parameter, 3 input */
static const unsigned char pn_kind[PN_NVR] = {{{", ".join(map(str, kind))}}};
static const double pn_min[PN_NVR] = {{{arr(lo)}}};
static const double pn_max[PN_NVR] = {{{arr(hi)}}};
static const char *const pn_name[PN_NVR] = {{{", ".join(f'"{x}"' for x in names)}}};

static fmi3Status pn_fail(casadi_fmi_memory *m, const char *func, const char *fmt, ...) {{
  char buf[400], msg[560];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(buf, sizeof buf, fmt, ap);
  va_end(ap);
  if (m && m->pn_log) {{
    snprintf(msg, sizeof msg, "[%s] %s: %s (t = %.17g)", m->pn_name, func, buf, m->t);
    m->pn_log(m->pn_env, fmi3Error, "logStatusError", msg);
  }}
  return fmi3Error;
}}

/* Checks a whole fmi3SetFloat64 call before anything is written, so a refused call changes nothing. */
static fmi3Status pn_check_set(casadi_fmi_memory *m, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 values[], size_t nv) {{
  size_t i;
  if (nv != nvr) return pn_fail(m, "fmi3SetFloat64", "nValues (%lu) != nValueReferences (%lu): this FMU has no arrays",
                                (unsigned long)nv, (unsigned long)nvr);
  for (i = 0; i < nvr; ++i) {{
    fmi3ValueReference r = vr[i];
    double v = values[i];
    if (r >= PN_NVR)
        return pn_fail(m, "fmi3SetFloat64", "value reference %u cannot be set (unknown or not a parameter/input)", r);
    switch (pn_kind[r]) {{
    case 1: case 2:
      if (pn_kind[r] == 2 && m->pn_initialized)
        return pn_fail(m, "fmi3SetFloat64",
                       "parameter %s is fixed: set it before fmi3ExitInitializationMode or Reset the FMU", pn_name[r]);
      if (!(isfinite(v) && v >= pn_min[r] && v <= pn_max[r]))
        return pn_fail(m, "fmi3SetFloat64", "parameter %s = %g is outside its declared range [%.17g, %.17g]",
                       pn_name[r], v, pn_min[r], pn_max[r]);
      break;
    case 3:
      if (!isfinite(v)) return pn_fail(m, "fmi3SetFloat64", "input %s = %g: must be a finite number", pn_name[r], v);
      break;
    default:
      if (m->pn_initialized)
        return pn_fail(m, "fmi3SetFloat64", "%s is calculated by the FMU and cannot be set after initialisation "
                       "(states: fmi3SetContinuousStates)", pn_name[r]);
      if (!isfinite(v)) return pn_fail(m, "fmi3SetFloat64", "%s = %g: must be a finite number", pn_name[r], v);
    }}
  }}
  return fmi3OK;
}}
"""


def patch_casadi_wrapper(c: str, state_vrs, start_vrs, nominals=None, guard=None) -> str:
    """Fix the defects of CasADi 3.8's generated FMI 3.0 ME wrapper (see module docstring)."""
    # strict C99: CasADi declares zero-size arrays ("x[N_Z] = {}") for a model without algebraic
    # variables or zero crossings (and work arrays of size 0); one spare element changes nothing
    # (the loops run to N_Z etc.)
    c = re.sub(r"\[(N_Z|N_ZERO|SZ_IW|SZ_W|SZ_ARG|SZ_RES)\]", r"[\1 + 1]", c)
    c = c.replace("= {};", "= {0};")
    # 0. fmi3GetNominalsOfContinuousStates returns 1.0 for every state; return the nominals that
    #    the XML declares (integrators weight their errors with them).
    if nominals is not None:
        vals = ", ".join(repr(float(v)) for v in nominals)
        c = _replace_once(
            c, "  // Not implemented: Assume 1 for now\n  size_t i;\n"
               "  for (i = 0; i < nContinuousStates; ++i) nominals[i] = 1;\n",
            "  /* patched by pneumo-cosim: the nominals declared in modelDescription.xml */\n"
            f"  static const fmi3Float64 nom[{len(nominals)}] = {{{vals}}};\n  size_t i;\n"
            "  (void)instance;\n"
            f"  if (nContinuousStates != {len(nominals)}) return fmi3Error;\n"
            "  for (i = 0; i < nContinuousStates; ++i) nominals[i] = nom[i];\n",
            "nominals")
    # 1. fmi3GetEventIndicators must succeed (and do nothing) when there are no indicators.
    c = _replace_once(c, "  // No zero crossings\n  return fmi3Fatal;",
                      "  // No zero crossings (patched by pneumo-cosim: fmi3OK, not fatal)\n"
                      "  (void)instance; (void)eventIndicators; (void)nEventIndicators;\n  return fmi3OK;",
                      "event indicators")
    # 2. Apply the <state>_start parameters when leaving initialization mode.
    n = len(state_vrs)
    init_code = (
        "FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {\n"
        "  /* patched by pneumo-cosim: states start at the <state>_start parameters */\n"
        f"  static const fmi3ValueReference sv[{n}] = {{{', '.join(map(str, state_vrs))}}};\n"
        f"  static const fmi3ValueReference pv[{n}] = {{{', '.join(map(str, start_vrs))}}};\n"
        "  casadi_fmi_memory* m = (casadi_fmi_memory*)instance;\n  size_t i;\n"
        f"  for (i = 0; i < {n}; ++i) m->v[var_offset[sv[i]]] = m->v[var_offset[pv[i]]];\n"
        "  m->up_to_date = 0;\n  return fmi3OK;\n}\n")
    c = re.sub(r"FMI3_Export fmi3Status fmi3ExitInitializationMode\(fmi3Instance instance\) \{.*?\n\}\n",
               lambda _: init_code, c, count=1, flags=re.S)
    if "patched by pneumo-cosim: states start" not in c:
        raise FmuBuildError("cannot patch CasADi's FMU wrapper (initialization)")
    # 3. FMU state: a copy of the whole memory block.
    state_impl = {
        "fmi3GetFMUState": ("(fmi3Instance instance,\n    fmi3FMUState* FMUState) {",
                            "  casadi_fmi_memory* s = *FMUState ? (casadi_fmi_memory*)*FMUState\n"
                            "      : (casadi_fmi_memory*)malloc(sizeof(casadi_fmi_memory));\n"
                            "  if (!s) return fmi3Error;\n"
                            "  memcpy(s, instance, sizeof(casadi_fmi_memory));\n"
                            "  *FMUState = s;\n  return fmi3OK;\n}"),
        "fmi3SetFMUState": ("(fmi3Instance instance,\n    fmi3FMUState  FMUState) {",
                            "  if (!FMUState) return fmi3Error;\n"
                            "  memcpy(instance, FMUState, sizeof(casadi_fmi_memory));\n"
                            "  ((casadi_fmi_memory*)instance)->up_to_date = 0;\n  return fmi3OK;\n}"),
        "fmi3FreeFMUState": ("(fmi3Instance instance,\n    fmi3FMUState* FMUState) {",
                             "  (void)instance;\n  if (FMUState && *FMUState) { free(*FMUState); *FMUState = 0; }\n"
                             "  return fmi3OK;\n}"),
    }
    for fn, (sig, body) in state_impl.items():
        old = f"FMI3_Export fmi3Status {fn}{sig}\n  // Not implemented\n  return fmi3Fatal;\n}}"
        c = _replace_once(c, old, f"FMI3_Export fmi3Status {fn}{sig}\n{body}", fn)
    if "#include <string.h>" not in c:
        c = c.replace("#include <fmi3Functions.h>", "#include <fmi3Functions.h>\n#include <stdlib.h>\n#include <string.h>", 1)
    if guard is not None:
        c = _patch_casadi_guard(c, *guard)
    return c


def _patch_casadi_guard(c: str, token: str, variables, bounds: dict) -> str:
    """4. Refuse misuse like the CS FMUs: a wrong instantiation token, non-finite inputs,
    parameters outside [min, max], fixed parameters and calculated variables set after
    initialisation, p_supply <= p_atm, each with fmi3Error and a logged message; log evaluation
    failures as such."""
    c = _replace_once(c, "} casadi_fmi_memory;\n",
                      "  // patched by pneumo-cosim: initialisation done, logger\n"
                      "  int pn_initialized;\n  fmi3LogMessageCallback pn_log;\n"
                      "  fmi3InstanceEnvironment pn_env;\n  char pn_name[128];\n"
                      "} casadi_fmi_memory;\n" + _me_guard_code(token, variables, bounds), "memory struct")
    c = _replace_once(c, "  // Allocate memory structure\n  m = (casadi_fmi_memory*)malloc(sizeof(casadi_fmi_memory));\n",
                      "  /* patched by pneumo-cosim: the token ties the binary to its modelDescription.xml */\n"
                      "  if (!instantiationToken || strcmp(instantiationToken, PN_TOKEN) != 0) {\n"
                      "    if (logMessage) logMessage(instanceEnvironment, fmi3Error, \"logStatusError\",\n"
                      "        \"fmi3InstantiateModelExchange: instantiation token does not match this FMU's \" PN_TOKEN\n"
                      "        \": use the modelDescription.xml of the same archive\");\n"
                      "    return 0;\n  }\n"
                      "  // Allocate memory structure\n  m = (casadi_fmi_memory*)malloc(sizeof(casadi_fmi_memory));\n",
                      "instantiation token")
    c = _replace_once(c, "    m->instance_name = instanceName;\n",
                      "    m->instance_name = instanceName;\n"
                      "    m->pn_log = logMessage;\n    m->pn_env = instanceEnvironment;\n"
                      "    snprintf(m->pn_name, sizeof m->pn_name, \"%s\", instanceName ? instanceName : \"plant\");\n",
                      "instance name")
    c = _replace_once(c, "  m->zeroind = -1;\n  m->continuous_states_changed = 0;\n",
                      "  m->zeroind = -1;\n  m->continuous_states_changed = 0;\n  m->pn_initialized = 0;\n", "reset")
    c = _replace_once(c, "  // Cast to memory struct\n  m = (casadi_fmi_memory*)instance;\n"
                         "  // Not evaluated\n  m->up_to_date = 0;\n",
                      "  // Cast to memory struct\n  m = (casadi_fmi_memory*)instance;\n"
                      "  if (pn_check_set(m, valueReferences, nValueReferences, values, nValues) != fmi3OK) return fmi3Error;\n"
                      "  // Not evaluated\n  m->up_to_date = 0;\n", "set checks")
    # the integrator's states do not go through the parameter/input checks
    c = _replace_once(c, "  return fmi3SetFloat64(instance, x_vr, N_X, continuousStates, nContinuousStates);\n",
                      "  casadi_fmi_memory* m = (casadi_fmi_memory*)instance;\n  size_t i;\n"
                      "  if (nContinuousStates != N_X) return pn_fail(m, \"fmi3SetContinuousStates\", "
                      "\"%lu states given, the FMU has %d\", (unsigned long)nContinuousStates, N_X);\n"
                      "  for (i = 0; i < N_X; ++i) m->v[var_offset[x_vr[i]]] = continuousStates[i];\n"
                      "  m->up_to_date = 0;\n  return fmi3OK;\n", "set states")
    c = _replace_once(c, "m->v[var_offset[pv[i]]];\n  m->up_to_date = 0;\n  return fmi3OK;\n}\n",
                      "m->v[var_offset[pv[i]]];\n"
                      "  if (!(m->v[var_offset[PN_VR_P_SUPPLY]] > m->v[var_offset[PN_VR_P_ATM]]))\n"
                      "    return pn_fail(m, \"fmi3ExitInitializationMode\", \"p_supply = %g Pa must be above p_atm = %g Pa\",\n"
                      "                   m->v[var_offset[PN_VR_P_SUPPLY]], m->v[var_offset[PN_VR_P_ATM]]);\n"
                      "  m->pn_initialized = 1;\n  m->up_to_date = 0;\n  return fmi3OK;\n}\n", "exit initialisation")
    c = c.replace("    if (evaluate(m)) return fmi3Error;\n",
                  "    if (evaluate(m)) return pn_fail(m, \"evaluate\", \"model evaluation failed at the current "
                  "states, inputs and parameters\");\n")
    c = _replace_once(c, "  // Initialize time\n  m->t = time;\n",
                      "  if (!isfinite(time)) return pn_fail(m, \"fmi3SetTime\", \"time %g is not finite\", time);\n"
                      "  // Initialize time\n  m->t = time;\n", "set time")
    return c


def patch_casadi_xml(xml: str, units, state_start: dict, exact_starts: dict, der_units: dict,
                      initial_deps: dict) -> str:
    # CasADi prints start values with 6 significant digits (the C code has them exactly)
    lines = xml.splitlines(keepends=True)
    for i, line in enumerate(lines):
        m = re.search(r' name="([^"]+)"', line)
        if m and m.group(1) in exact_starts and ' start="' in line:
            lines[i] = re.sub(r' start="[^"]*"', f' start="{num(exact_starts[m.group(1)])}"', line, count=1)
    xml = "".join(lines)
    # names such as __assign__der(x)__ are not legal structured names: drop the parentheses
    xml = re.sub(r'name="__assign__der\(([^)"]+)\)__"', r'name="__assign__der_\1__"', xml)
    xml = xml.replace('<ModelExchange ', '<ModelExchange canGetAndSetFMUState="true" ', 1)
    ud = unit_definitions(units)
    ET.indent(ud, "  ", level=2)
    unit_xml = "    " + ET.tostring(ud, encoding="unicode") + "\n"
    exp = (f'    <DefaultExperiment startTime="0" stopTime="2" tolerance="{num(EXPERIMENT_TOLERANCE)}" '
           f'stepSize="{num(EXPERIMENT_STEP)}"/>\n')
    # CasADi writes an empty <UnitDefinitions> block of its own: replace it
    xml = re.sub(r"    <UnitDefinitions>.*?</UnitDefinitions>\n", "", xml, count=1, flags=re.S)
    xml = re.sub(r"    <DefaultExperiment[^>]*/>\n", "", xml, count=1)
    xml = xml.replace("    <ModelVariables>", unit_xml + exp + "    <ModelVariables>", 1)
    # units of time and of the state derivatives
    xml = xml.replace('<Float64 causality="independent" name="time"',
                      '<Float64 causality="independent" unit="s" name="time"', 1)
    for name, unit in der_units.items():
        xml = re.sub(rf'(<Float64 derivative="\d+" name="{re.escape(name)}")', rf'\1 unit="{unit}"', xml, count=1)
    # InitialUnknowns: the states come from the <state>_start parameters, and the outputs and
    # derivatives depend on the input, the parameters and those start values (not on the states,
    # which are unknowns in initialisation mode)
    def initial(m):
        vr = int(m.group(1))
        deps = initial_deps.get(vr)
        if deps is None:
            raise FmuBuildError(f"InitialUnknown {vr}: no dependencies computed; CasADi's XML changed")
        return f'<InitialUnknown dependencies="{" ".join(map(str, deps))}" valueReference="{vr}"/>'
    xml = re.sub(r'<InitialUnknown dependencies="[^"]*" valueReference="(\d+)"/>', initial, xml)
    return xml


if __name__ == "__main__":  # the export, run by _export in the directory to write into
    _ident, _params = sys.argv[1], pickle.loads(Path(sys.argv[2]).read_bytes())
    try:
        _files = me_dae(_ident, _params).export_fmu({"no_warning": True, "with_serialization": False})
    except RuntimeError as exc:
        sys.exit(str(exc).splitlines()[-1])
    print(json.dumps(dict(_files)))
