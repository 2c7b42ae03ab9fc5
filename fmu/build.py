"""Build FMUs of the pneumatic plant.

Three kinds are produced from the CasADi model in :mod:`models.plant`:

* FMI 2.0 Co-Simulation and FMI 3.0 Co-Simulation: CasADi generates C code of the right-hand
  side ``f``, its Jacobian ``df/dz`` and the outputs ``h``; a hand-written FMI wrapper
  (``fmu/c/fmi2_cs.c`` or ``fmu/c/fmi3_cs.c``) integrates it over each communication step with the
  RODAS4 Rosenbrock solver of ``fmu/c/plant_solver.c``.
* FMI 3.0 Model Exchange: CasADi's own exporter (``DaeBuilder.export_fmu``). Its output is
  post-processed before compiling: variable names like ``__assign__der(x)__`` are renamed so that
  ``fmpy.validation`` accepts them under the structured naming convention, UnitDefinitions and the
  FMU-state capability are added, ``fmi3GetEventIndicators`` no longer returns fatal for a model
  without event indicators, the ``<state>_start`` parameters are applied in
  ``fmi3ExitInitializationMode``, ``fmi3GetNominalsOfContinuousStates`` returns the declared
  nominals (not 1.0) and get/set FMU state is implemented.

Builds are cached under ``~/.cache/pneumo-cosim/fmu`` (or ``$PNEUMO_CACHE``) by a hash of every
input: the C sources, this file, the model sources, the parameter values and options, the compiler
flags and the compiler version. A repeated call returns the cached archive without compiling.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import casadi as ca
import numpy as np

from models.parameters import PAPER_PARAMETERS, ParameterSet, atomic_write_bytes

from .errors import FmuBuildError

C_DIR = Path(__file__).resolve().parent / "c"
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
CFLAGS = ["-O2", "-fPIC", "-shared"]
BUILD_FORMAT = 3  # bump to invalidate caches when the layout of the archive changes

MODEL_NAME = "pneumo_plant"
IDENTIFIERS = {(2, "cs"): "pneumo_plant_cs2", (3, "cs"): "pneumo_plant_cs3", (3, "me"): "pneumo_plant_me3"}
PLATFORM_DIR = {2: "linux64", 3: "x86_64-linux"}

# Default tolerances of the Co-Simulation solver, on the scaled states (pressures in 1e5 Pa,
# temperatures in 300 K). Chosen so that trajectories match models.simulate to 1e-6 (see
# tests/test_fmu_accuracy.py) at a cost of about one internal step per 1/9100 s doStep.
DEFAULT_RTOL = 1e-8
DEFAULT_ATOL = 1e-8
DEFAULT_MAX_STEPS = 100000

#: Number of real (non-cached) builds done by this process, for tests and diagnostics.
BUILD_COUNT = 0

_CS_SOURCES = {2: ["fmi2_cs.c", "plant_core.c", "plant_solver.c", "plant_model.c"],
               3: ["fmi3_cs.c", "plant_core.c", "plant_solver.c", "plant_model.c"]}
_CS_HEADERS = ["plant_core.h", "plant_solver.h", "plant_model.h", "plant_config.h"]


def fmi_headers_dir() -> Path:
    """Directory with the FMI 2.0/3.0 C headers (shipped with FMPy)."""
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").exists() or not (d / "fmi3Functions.h").exists():
        raise FmuBuildError(f"FMI headers not found in {d}; reinstall fmpy (pip install --force-reinstall fmpy)")
    return d


def default_cache_dir() -> Path:
    env = os.environ.get("PNEUMO_CACHE")
    base = Path(env).expanduser() if env else Path.home() / ".cache" / "pneumo-cosim"
    return base / "fmu"


def _compiler() -> str:
    return os.environ.get("CC", "gcc")


def compiler_version() -> str:
    cc = _compiler()
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        raise FmuBuildError(
            f"C compiler '{cc}' is not available ({exc}); install gcc or set CC to a C compiler"
        ) from None
    return out.splitlines()[0] if out else cc


def _check_args(fmi_version, kind) -> tuple[int, str]:
    try:
        v = int(fmi_version)
    except (TypeError, ValueError):
        v = None
    if v not in (2, 3):
        raise ValueError(f"fmi_version = {fmi_version!r}: use 2 or 3")
    if kind not in ("cs", "me"):
        raise ValueError(f"kind = {kind!r}: use 'cs' (Co-Simulation) or 'me' (Model Exchange)")
    if (v, kind) not in IDENTIFIERS:
        raise ValueError("FMI 2.0 Model Exchange is not built; use --fmi 3 --kind me or --kind cs")
    return v, kind


def _hash_inputs(v: int, kind: str, params: ParameterSet) -> str:
    h = hashlib.sha256()
    h.update(f"format={BUILD_FORMAT};v={v};kind={kind};flags={' '.join(CFLAGS)};".encode())
    h.update(f"cc={compiler_version()};casadi={ca.__version__};".encode())
    h.update(f"rtol={DEFAULT_RTOL};atol={DEFAULT_ATOL};".encode())
    for name in sorted(params.values):
        h.update(f"{name}={params.values[name]!r};".encode())
    h.update(repr(params.options).encode())
    files = sorted(C_DIR.glob("*.[ch]")) + [Path(__file__).resolve()] + sorted(MODELS_DIR.glob("*.py"))
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def build_fmu(fmi_version: int = 2, kind: str = "cs", params: ParameterSet | None = None,
              out: str | os.PathLike | None = None, cache_dir: str | os.PathLike | None = None) -> Path:
    """Build (or fetch from the cache) an FMU of the plant and return its path.

    Parameters
    ----------
    fmi_version : 2 or 3
    kind : "cs" or "me"
        Co-Simulation (FMI 2.0 and 3.0) or Model Exchange (FMI 3.0, CasADi exporter).
    params : ParameterSet, optional
        Start values of the tunable parameters and the model options (default: the paper set).
        The state start values default to the trim at ``beta_mid_counts``.
    out : path, optional
        Where to write the ``.fmu`` (atomically). Default: the cache entry itself.
    cache_dir : path, optional
        Cache directory (default ``$PNEUMO_CACHE/fmu`` or ``~/.cache/pneumo-cosim/fmu``).
    """
    global BUILD_COUNT
    v, kind = _check_args(fmi_version, kind)
    params = params or ParameterSet.paper()
    if not isinstance(params, ParameterSet):
        raise ValueError(f"params must be a ParameterSet, got {type(params).__name__}")
    if out is not None and Path(out).suffix != ".fmu":
        raise ValueError(f"output file '{out}' must end in .fmu")
    ident = IDENTIFIERS[(v, kind)]
    key = _hash_inputs(v, kind, params)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    cached = cache / key[:20] / f"{ident}.fmu"
    if not cached.exists():
        guid = "{" + str(uuid.UUID(key[:32])) + "}"
        with tempfile.TemporaryDirectory(prefix="pneumo_fmu_") as tmp:
            if kind == "cs":
                data = _build_cs(v, ident, guid, params, Path(tmp))
            else:
                data = _build_me3(ident, guid, params, Path(tmp))
        atomic_write_bytes(cached, data)
        BUILD_COUNT += 1
    if out is None:
        return cached
    out = Path(out)
    if out.resolve() != cached.resolve():
        atomic_write_bytes(out, cached.read_bytes())
    return out


def default_fmu_path() -> Path:
    """The master's built-in plant: FMI 2.0 Co-Simulation FMU of the paper parameters."""
    return build_fmu(2, "cs")


# --------------------------------------------------------------------------------------------
# shared metadata


def _num(x: float) -> str:
    return repr(float(x))


def _variables(params: ParameterSet):
    """Model, trim and the variable lists used by all FMU kinds."""
    from models.plant import OUTPUTS, build_plant
    from models.trim import find_trim

    model = build_plant(params.options)
    trim = find_trim(params["beta_mid_counts"], params, model)
    outputs = [(name, unit, desc) for name, unit, desc in OUTPUTS]
    pars = [(p.name, p.unit, f"{p.description} [{p.source}]", params[p.name]) for p in PAPER_PARAMETERS]
    starts = [(f"{s.name}_start", s.unit, f"start value of the state {s.name} ({s.description}); "
               f"default: trim at beta = {params['beta_mid_counts']:g} counts", trim.x_si[s.name])
              for s in model.states]
    return model, trim, outputs, pars, starts


def _units(*lists) -> list[str]:
    seen = []
    for lst in lists:
        for item in lst:
            if item[1] and item[1] not in seen:
                seen.append(item[1])
    return seen


def _unit_definitions(units) -> str:
    return "  <UnitDefinitions>\n" + "".join(f"    <Unit name={quoteattr(u)}/>\n" for u in units) + \
        "  </UnitDefinitions>\n"


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _gcc(sources: list[Path], include: list[Path], out: Path) -> None:
    cmd = [_compiler(), *CFLAGS, *[f"-I{d}" for d in include], *map(str, sources), "-o", str(out), "-lm"]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        raise FmuBuildError(f"cannot run the C compiler '{cmd[0]}' ({exc}); install gcc or set CC") from None
    if res.returncode != 0:
        raise FmuBuildError(f"compiling the FMU failed ({' '.join(cmd[:4])} ...):\n{res.stderr[-3000:]}")


def _zip(root: Path) -> bytes:
    tmp = root.parent / (root.name + ".zip")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for f in sorted(root.rglob("*")):
            if f.is_file():
                zf.write(f, f.relative_to(root).as_posix())
    return tmp.read_bytes()


# --------------------------------------------------------------------------------------------
# Co-Simulation (FMI 2.0 and 3.0)


def _generate_model_code(model, src: Path) -> dict:
    z, u, p = model.expr["z"], model.expr["u"], model.expr["p"]
    zdot, y = model.expr["zdot"], model.expr["y"]
    jac = ca.densify(ca.jacobian(zdot, z))
    # Everything that depends only on (u, p) -- constant over a communication step -- is computed
    # once per step by plant_pre; plant_f / plant_fj then evaluate only the state-dependent part.
    (ef, ej), syms, pars = ca.extract_parametric([zdot, jac], ca.vertcat(u, p))
    c = ca.vertcat(*syms) if syms else ca.SX.sym("c0", 0)
    cexpr = ca.vertcat(*pars) if pars else ca.SX(0, 1)
    opts = {"cse": True}
    funcs = [ca.Function("plant_pre", [u, p], [cexpr], opts),
             ca.Function("plant_f", [z, c, u, p], [ef], opts),
             ca.Function("plant_fj", [z, c, u, p], [ef, ej], opts),
             ca.Function("plant_h", [z, u, p], [y], opts)]
    cwd = os.getcwd()
    os.chdir(src)
    try:
        cg = ca.CodeGenerator("plant_model.c", {"with_header": True, "casadi_real": "double",
                                                "casadi_int": "long long int"})
        for f in funcs:
            cg.add(f)
        cg.generate()
    finally:
        os.chdir(cwd)
    return {"nc": int(c.numel()),
            "sz_w": max(f.sz_w() for f in funcs), "sz_iw": max(f.sz_iw() for f in funcs),
            "sz_arg": max(f.sz_arg() for f in funcs), "sz_res": max(f.sz_res() for f in funcs)}


def _config_header(model, trim, params, guid, sizes) -> str:
    def arr(vals):
        return "{" + ", ".join(_num(v) for v in vals) + "}"

    x0 = [trim.x_si[s.name] for s in model.states]
    return f"""/* plant_config.h -- generated by fmu/build.py; do not edit. */
#ifndef PNEUMO_PLANT_CONFIG_H
#define PNEUMO_PLANT_CONFIG_H
#define PLANT_NX {model.nx}
#define PLANT_NP {len(PAPER_PARAMETERS)}
#define PLANT_NY {len(model.output_names)}
#define PLANT_NC {sizes['nc']}
#define PLANT_SZ_W {sizes['sz_w']}
#define PLANT_SZ_IW {sizes['sz_iw']}
#define PLANT_SZ_ARG {sizes['sz_arg']}
#define PLANT_SZ_RES {sizes['sz_res']}
#define PLANT_GUID "{guid}"
#define PLANT_U_DEFAULT {_num(trim.u)}
#define PLANT_RTOL_DEFAULT {_num(DEFAULT_RTOL)}
#define PLANT_ATOL_DEFAULT {_num(DEFAULT_ATOL)}
#define PLANT_MAX_STEPS_DEFAULT {DEFAULT_MAX_STEPS}
/* parameters in the order of models.parameters.PAPER_PARAMETERS */
static const double PLANT_P_DEFAULT[PLANT_NP] = {arr(params.vector())};
/* start state in SI ({', '.join(model.state_names)}): trim at beta = {params['beta_mid_counts']:g} counts */
static const double PLANT_X0_DEFAULT[PLANT_NX] = {arr(x0)};
/* state scaling z = x_SI / scale */
static const double PLANT_SCALE[PLANT_NX] = {arr(model.scale)};
#endif
"""


def _cs_model_description(v: int, ident: str, guid: str, model, trim, outputs, pars, starts) -> str:
    """modelDescription.xml of the Co-Simulation FMUs (layout of fmu/c/plant_core.h)."""
    units = _units([("u", "V")], outputs, pars, starts, [("tol", "1")])
    solver = [("solver_rtol", "1", "relative tolerance of the RODAS4 solver on the scaled states",
               DEFAULT_RTOL, 3000),
              ("solver_atol", "1", "absolute tolerance of the RODAS4 solver on the scaled states "
               "(pressures in 1e5 Pa, temperatures in 300 K)", DEFAULT_ATOL, 3001)]
    u_desc = "servovalve voltage (held constant over each communication step)"
    step = 1.0 / 9100.0
    desc = ("Pneumatic servo-actuator arm after Bobrow & Jabbari: CasADi-generated model, "
            "RODAS4 integration with error control in each communication step")
    if v == 2:
        rows = []  # (xml, is_output)
        rows.append(("    <ScalarVariable name=\"u_valve\" valueReference=\"1\" causality=\"input\" "
                     f"variability=\"continuous\" description={quoteattr(u_desc)}>\n"
                     f"      <Real unit=\"V\" start=\"{_num(trim.u)}\"/>\n    </ScalarVariable>\n", False))
        for i, (name, unit, d) in enumerate(outputs):
            rows.append((f"    <ScalarVariable name={quoteattr(name)} valueReference=\"{100 + i}\" "
                         f"causality=\"output\" variability=\"continuous\" initial=\"calculated\" "
                         f"description={quoteattr(d)}>\n      <Real unit={quoteattr(unit)}/>\n"
                         "    </ScalarVariable>\n", True))
        for i, (name, unit, d, val) in enumerate(pars):
            rows.append((f"    <ScalarVariable name={quoteattr(name)} valueReference=\"{1000 + i}\" "
                         f"causality=\"parameter\" variability=\"tunable\" initial=\"exact\" "
                         f"description={quoteattr(d)}>\n      <Real unit={quoteattr(unit)} start=\"{_num(val)}\"/>\n"
                         "    </ScalarVariable>\n", False))
        for i, (name, unit, d, val) in enumerate(starts):
            rows.append((f"    <ScalarVariable name={quoteattr(name)} valueReference=\"{2000 + i}\" "
                         f"causality=\"parameter\" variability=\"fixed\" initial=\"exact\" "
                         f"description={quoteattr(d)}>\n      <Real unit={quoteattr(unit)} start=\"{_num(val)}\"/>\n"
                         "    </ScalarVariable>\n", False))
        for name, unit, d, val, vr in solver:
            rows.append((f"    <ScalarVariable name=\"{name}\" valueReference=\"{vr}\" causality=\"parameter\" "
                         f"variability=\"tunable\" initial=\"exact\" description={quoteattr(d)}>\n"
                         f"      <Real unit=\"{unit}\" start=\"{_num(val)}\" min=\"1e-15\" max=\"0.1\"/>\n"
                         "    </ScalarVariable>\n", False))
        out_idx = [k + 1 for k, (_, is_out) in enumerate(rows) if is_out]
        unknowns = "".join(f"      <Unknown index=\"{k}\"/>\n" for k in out_idx)
        srcs = "".join(f"      <File name=\"{f}\"/>\n" for f in _CS_SOURCES[2])
        return (
            '<?xml version="1.0" encoding="UTF-8"?>\n'
            f'<fmiModelDescription fmiVersion="2.0" modelName="{MODEL_NAME}" guid="{guid}" '
            f'description={quoteattr(desc)} generationTool="pneumo-cosim fmu.build" '
            f'generationDateAndTime="{_now()}" variableNamingConvention="structured" numberOfEventIndicators="0">\n'
            f'  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true" '
            'canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true" '
            'canInterpolateInputs="false" maxOutputDerivativeOrder="0">\n'
            f'    <SourceFiles>\n{srcs}    </SourceFiles>\n  </CoSimulation>\n'
            + _unit_definitions(units)
            + '  <LogCategories>\n    <Category name="logStatusError"/>\n  </LogCategories>\n'
            f'  <DefaultExperiment startTime="0" stopTime="2" stepSize="{_num(step)}"/>\n'
            '  <ModelVariables>\n' + "".join(r for r, _ in rows) + '  </ModelVariables>\n'
            '  <ModelStructure>\n'
            f'    <Outputs>\n{unknowns}    </Outputs>\n'
            f'    <InitialUnknowns>\n{unknowns}    </InitialUnknowns>\n'
            '  </ModelStructure>\n</fmiModelDescription>\n')
    # FMI 3.0
    rows = ['    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" '
            'description="simulation time"/>\n',
            f'    <Float64 name="u_valve" valueReference="1" causality="input" variability="continuous" '
            f'description={quoteattr(u_desc)} unit="V" start="{_num(trim.u)}"/>\n']
    for i, (name, unit, d) in enumerate(outputs):
        rows.append(f'    <Float64 name={quoteattr(name)} valueReference="{100 + i}" causality="output" '
                    f'variability="continuous" initial="calculated" description={quoteattr(d)} unit={quoteattr(unit)}/>\n')
    for i, (name, unit, d, val) in enumerate(pars):
        rows.append(f'    <Float64 name={quoteattr(name)} valueReference="{1000 + i}" causality="parameter" '
                    f'variability="tunable" initial="exact" description={quoteattr(d)} unit={quoteattr(unit)} '
                    f'start="{_num(val)}"/>\n')
    for i, (name, unit, d, val) in enumerate(starts):
        rows.append(f'    <Float64 name={quoteattr(name)} valueReference="{2000 + i}" causality="parameter" '
                    f'variability="fixed" initial="exact" description={quoteattr(d)} unit={quoteattr(unit)} '
                    f'start="{_num(val)}"/>\n')
    for name, unit, d, val, vr in solver:
        rows.append(f'    <Float64 name="{name}" valueReference="{vr}" causality="parameter" variability="tunable" '
                    f'initial="exact" description={quoteattr(d)} unit="{unit}" start="{_num(val)}" '
                    'min="1e-15" max="0.1"/>\n')
    outs = "".join(f'    <Output valueReference="{100 + i}"/>\n' for i in range(len(outputs)))
    inits = "".join(f'    <InitialUnknown valueReference="{100 + i}"/>\n' for i in range(len(outputs)))
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<fmiModelDescription fmiVersion="3.0" modelName="{MODEL_NAME}" instantiationToken="{guid}" '
        f'description={quoteattr(desc)} generationTool="pneumo-cosim fmu.build" '
        f'generationDateAndTime="{_now()}" variableNamingConvention="structured">\n'
        f'  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true" '
        'canGetAndSetFMUState="true" canSerializeFMUState="true" canReturnEarlyAfterIntermediateUpdate="false" '
        'providesIntermediateUpdate="false" hasEventMode="false" maxOutputDerivativeOrder="0" '
        'fixedInternalStep="false"/>\n'
        + _unit_definitions(units)
        + '  <LogCategories>\n    <Category name="logStatusError"/>\n  </LogCategories>\n'
        f'  <DefaultExperiment startTime="0" stopTime="2" stepSize="{_num(step)}"/>\n'
        '  <ModelVariables>\n' + "".join(rows) + '  </ModelVariables>\n'
        f'  <ModelStructure>\n{outs}{inits}  </ModelStructure>\n</fmiModelDescription>\n')


def _build_description(ident: str, sources: list[str]) -> str:
    files = "".join(f'      <SourceFile name="{f}"/>\n' for f in sources)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{ident}">\n'
            f'    <SourceFileSet language="C99">\n{files}    </SourceFileSet>\n'
            '  </BuildConfiguration>\n</fmiBuildDescription>\n')


def _build_cs(v: int, ident: str, guid: str, params: ParameterSet, tmp: Path) -> bytes:
    model, trim, outputs, pars, starts = _variables(params)
    root = tmp / "fmu"
    src = root / "sources"
    binp = root / "binaries" / PLATFORM_DIR[v]
    src.mkdir(parents=True)
    binp.mkdir(parents=True)
    sizes = _generate_model_code(model, src)
    (src / "plant_config.h").write_text(_config_header(model, trim, params, guid, sizes))
    for name in _CS_SOURCES[v] + _CS_HEADERS:
        if not (src / name).exists():
            shutil.copy2(C_DIR / name, src / name)
    _gcc([src / f for f in _CS_SOURCES[v]], [src, fmi_headers_dir()], binp / f"{ident}.so")
    (root / "modelDescription.xml").write_text(
        _cs_model_description(v, ident, guid, model, trim, outputs, pars, starts))
    if v == 3:
        (src / "buildDescription.xml").write_text(_build_description(ident, _CS_SOURCES[3]))
    return _zip(root)


# --------------------------------------------------------------------------------------------
# Model Exchange (FMI 3.0) through CasADi's exporter


def _build_me3(ident: str, guid: str, params: ParameterSet, tmp: Path) -> bytes:
    from models.plant import plant_equations

    model, trim, outputs, pars, starts = _variables(params)
    dae = ca.DaeBuilder(ident)
    P = {}
    for name, unit, d, val in pars:
        P[name] = dae.add(name, "parameter", "tunable", {"start": float(val), "unit": unit, "description": d})
    start_syms = {}
    for (name, unit, d, val), s in zip(starts, model.states):
        start_syms[s.name] = dae.add(name, "parameter", "fixed", {"start": float(val), "unit": unit,
                                                                   "description": d})
    u = dae.add("u_valve", "input", {"start": float(trim.u), "unit": "V", "description": "servovalve voltage"})
    out_desc = {n: (un, d) for n, un, d in outputs}
    x = {}
    for s in model.states:
        un, d = out_desc.get(s.name, (s.unit, s.description))
        x[s.name] = dae.add(s.name, "output", {"start": float(trim.x_si[s.name]), "unit": un,
                                               "nominal": float(s.scale), "description": d})
    xdot, outs = plant_equations(x, u, P, model.options)
    for s in model.states:
        dae.eq(dae.der(x[s.name]), xdot[s.name])
    for name, un, d in outputs:
        if name in x:
            continue
        y = dae.add(name, "output", {"unit": un, "description": d})
        dae.eq(y, outs[name])

    work = tmp / "export"
    work.mkdir()
    cwd = os.getcwd()
    os.chdir(work)
    try:
        files = dae.export_fmu({"no_warning": True, "with_serialization": False})
    except RuntimeError as exc:
        raise FmuBuildError(f"CasADi's FMU exporter failed: {str(exc).splitlines()[-1]}") from None
    finally:
        os.chdir(cwd)

    root = tmp / "fmu"
    for local, arc in files.items():
        dest = root / arc
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(work / local, dest)
    md_path = root / "modelDescription.xml"
    xml = md_path.read_text()
    import xml.etree.ElementTree as ET

    vr_of = {e.get("name"): int(e.get("valueReference"))
             for e in ET.fromstring(xml.encode()).find("ModelVariables")}
    state_vrs = [vr_of[s.name] for s in model.states]
    start_vrs = [vr_of[f"{s.name}_start"] for s in model.states]
    wrap = root / "sources" / f"{ident}_wrap.c"
    wrap.write_text(_patch_casadi_wrapper(wrap.read_text(), state_vrs, start_vrs,
                                          [float(s.scale) for s in model.states]))
    exact = {n: v for n, _, _, v in pars + starts}
    exact["u_valve"] = trim.u
    exact.update({s.name: trim.x_si[s.name] for s in model.states})
    md_path.write_text(_patch_casadi_xml(xml, guid, _units([("u", "V")], outputs, pars, starts),
                                         dict(zip(state_vrs, start_vrs)), exact))
    csrc = sorted((root / "sources").glob("*.c"))
    binp = root / "binaries" / PLATFORM_DIR[3]
    binp.mkdir(parents=True, exist_ok=True)
    _gcc(csrc, [root / "sources", fmi_headers_dir()], binp / f"{ident}.so")
    return _zip(root)


def _replace_once(text: str, old: str, new: str, what: str) -> str:
    if text.count(old) != 1:
        raise FmuBuildError(f"cannot patch CasADi's FMU wrapper ({what}): the generated code changed; "
                            f"casadi {ca.__version__} is expected to be 3.8.x")
    return text.replace(old, new)


def _patch_casadi_wrapper(c: str, state_vrs, start_vrs, nominals=None) -> str:
    """Fix the defects of CasADi 3.8's generated FMI 3.0 ME wrapper (see module docstring)."""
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
    return c


def _patch_casadi_xml(xml: str, guid: str, units, state_start: dict, exact_starts: dict) -> str:
    # CasADi prints start values with 6 significant digits (the C code has them exactly)
    lines = xml.splitlines(keepends=True)
    for i, line in enumerate(lines):
        m = re.search(r' name="([^"]+)"', line)
        if m and m.group(1) in exact_starts and ' start="' in line:
            lines[i] = re.sub(r' start="[^"]*"', f' start="{_num(exact_starts[m.group(1)])}"', line, count=1)
    xml = "".join(lines)
    # names such as __assign__der(x)__ are not legal structured names: drop the parentheses
    xml = re.sub(r'name="__assign__der\(([^)"]+)\)__"', r'name="__assign__der_\1__"', xml)
    xml = xml.replace('<ModelExchange ', '<ModelExchange canGetAndSetFMUState="true" ', 1)
    unit_xml = "    <UnitDefinitions>\n" + "".join(f"        <Unit name={quoteattr(u)}/>\n" for u in units) + \
        "    </UnitDefinitions>\n"
    exp = f'    <DefaultExperiment startTime="0" stopTime="2" stepSize="{_num(1.0 / 9100.0)}"/>\n'
    xml = xml.replace("    <ModelVariables>", unit_xml + exp + "    <ModelVariables>", 1)
    # states are initialised from the <state>_start parameters
    for svr, pvr in state_start.items():
        xml = xml.replace(f'<InitialUnknown dependencies="{svr}" valueReference="{svr}"/>',
                          f'<InitialUnknown dependencies="{pvr}" valueReference="{svr}"/>')
    return xml
