"""Small test FMUs written in C (sources in tests/fmus/), compiled with gcc and zipped by the tests.

:func:`build_test_fmu` compiles every model on the project's FMI framework, as the plant and
controller FMUs are built: ``fmu/c/fmi<N>_functions.c + fmi_instance.c`` over the model file
``<model>.c``, with ``<model>_fmi_model.h`` as ``fmi_model.h`` (the model's state, the functions of
tests/fmus/test_core.h and the framework's FI_* settings: FI_BOTH_INTERFACES, FI_DISCRETE_INPUT,
FI_APPROX; for ball the event indicators and discrete updates FI_NZ, FI_EVENTS; for linear and ss the
structural parameters, arrays and types FI_STRUCTURAL, FI_SIZE, FI_TYPED; for ss the failure hooks
FI_STEP_STATUS, FI_ON_CALL, FI_TERMINATE_AFTER_ERROR; see fmu/c/fmi_instance.h). It writes an ``.fmu``
archive whose modelDescription.xml is generated here from the compact specs in :data:`MODELS`. The
same specs produce the header ``model_vars.h`` (value references ``VR_<name>`` and start values
``START_<name>``) that the model sources include, so the XML and the binaries cannot disagree.

Models (value references are identical in FMI 2 and FMI 3; ``vr 0`` is ``time``):

* ``ball`` (FMI 2, 3): bouncing ball with a state event (impact), a time event (kick at
  ``t_kick``), a terminate request (ME, at impact ``max_bounces``) and an input ``a_in``; CS steps
  are exact (analytic impact times).
* ``arm3`` (FMI 2, 3): third-order linear plant of tests/resources/third_party/linear_plant.py
  (equations: tests/fmus/arm3_plant.h); CS steps are exact for an input held over the step.
* ``ss`` (FMI 3): x' = A x + B u, y = C x + D u with u, y, x sized by the structural parameters
  m, n, r (the Reference FMUs' StateSpace); x is a local state with initial="exact"; doStep returns
  fmi3Fatal after ``t_fatal`` (and the FMU aborts on any later call, which FMI forbids) and
  fmi3Error after ``t_error`` (and then refuses fmi3Terminate).
* ``static`` (FMI 2, 3): no states, y = k u + c (feedthrough) and a discrete input ud -> yd.
* ``osc`` (FMI 2, 3): damped oscillator without inputs; outputs pos (initial="exact") and vel
  (initial="approx") are its states; ME directional derivatives, wrong for the outputs with
  ``dd_bug = 1``.
* ``crashy`` (FMI 2, 3, Co-Simulation only): ``arm3`` (crashy.c includes arm3.c) with two
  parameters more, whose doStep segfaults, aborts, blocks in C or calls ``_exit`` at
  ``crash_time`` (parameter ``crash_mode``): the plant crashes of the isolation tests.
* ``linear`` (FMI 3): x' = A x + B k32 u, y = C x + D k32 u with arrays sized by the structural
  parameter ``n``, and Float32, Int32, UInt64, Boolean variables; CS steps use RK4 with 20 substeps.

Session fixtures (import them explicitly: ``from c_fmus import ball2, ...``) build into
``tmp_path_factory.getbasetemp() / "c_fmus"``: ``ball2``, ``ball3``, ``arm3_2``, ``arm3_3``,
``linear3`` (ME and CS) and ``ball2_me``, ``ball3_me``, ``arm3_2_me``, ``arm3_3_me``, ``linear3_me``
(ME only: no CoSimulation element).
"""
from __future__ import annotations

import hashlib
import os
import pathlib
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import pytest

SRC_DIR = pathlib.Path(__file__).resolve().parent / "fmus"
CFLAGS = ["-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-std=c99", "-Wall", "-Wextra",
          "-Wno-unused-parameter"]
PLATFORM = {2: "linux64", 3: "x86_64-linux"}
GENERATION_TOOL = "pneumo-cosim tests/c_fmus.py"


@dataclass(frozen=True)
class Var:
    name: str
    vr: int
    type: str = "Float64"            # Float64, Float32, Int32, UInt64, Boolean (FMI 3 names)
    causality: str = "local"
    variability: str = "continuous"
    initial: str | None = None
    start: object = None              # scalar, or a sequence for arrays (row-major)
    unit: str | None = None
    description: str = ""
    derivative: str | None = None     # name of the state this variable is the derivative of
    dims: tuple = ()                  # names of the (structural) variables giving the dimensions
    min: object = None
    max: object = None
    deps: tuple | None = None         # Outputs / Derivatives dependencies (names); None: not declared
    init_deps: tuple | None = None    # InitialUnknowns dependencies (names); None: not declared


def _out(name, vr, unit, description, deps, init_deps, variability="continuous", dims=()):
    return Var(name, vr, causality="output", variability=variability, initial="calculated", unit=unit,
               description=description, deps=deps, init_deps=init_deps, dims=dims)


def _param(name, vr, start, unit, description, variability="tunable", type="Float64", dims=(), **kw):
    return Var(name, vr, type=type, causality="parameter", variability=variability, start=start, unit=unit,
               description=description, dims=dims, **kw)


TIME = Var("time", 0, causality="independent", unit="s", description="simulation time")

BALL = [
    TIME,
    _out("h", 1, "m", "height", ("h",), ("h0",)),
    Var("der(h)", 2, initial="calculated", unit="m/s", description="der(height)", derivative="h",
        deps=("v",), init_deps=("v0",)),
    _out("v", 3, "m/s", "velocity", ("v",), ("v0",)),
    Var("der(v)", 4, initial="calculated", unit="m/s2", description="der(velocity)", derivative="v",
        deps=("a_in", "h", "v"), init_deps=("a_in", "g", "h0", "v0")),
    _out("bounces", 5, None, "number of impacts so far", (), (), variability="discrete"),
    Var("z", 6, initial="calculated", unit="m",
        description="event indicator: h in flight, a_in - g while resting"),
    Var("a_in", 7, causality="input", start=0.0, unit="m/s2", description="extra acceleration"),
    _param("g", 8, 9.81, "m/s2", "gravity acceleration"),
    _param("e", 9, 0.7, None, "coefficient of restitution"),
    _param("h0", 10, 1.0, "m", "initial height", variability="fixed"),
    _param("v0", 11, 0.0, "m/s", "initial velocity", variability="fixed"),
    _param("t_kick", 12, 1.5, "s", "time of the kick (time event)"),
    _param("dv_kick", 13, 3.0, "m/s", "velocity added by the kick"),
    _param("max_bounces", 14, 0.0, None, "ME: request terminateSimulation at this impact (0: never)"),
]

ARM3 = [
    TIME,
    Var("u", 1, causality="input", start=0.0, unit="V", description="input voltage"),
    _param("tau", 2, 0.015, "s", "pressure-loop time constant"),
    _param("J_hat", 3, 0.15, "kg.m2", "arm inertia estimate"),
    _param("gain", 4, 1.0, "N.m/V", "torque per volt"),
    _param("beta0", 5, 0.0, "rad", "initial arm angle", variability="fixed"),
    _param("omega0", 6, 0.0, "rad/s", "initial arm rate", variability="fixed"),
    _param("P0", 7, 0.0, "N.m", "initial loop output", variability="fixed"),
    _out("beta", 8, "rad", "arm angle", ("beta",), ("beta0",)),
    _out("omega", 9, "rad/s", "arm rate", ("omega",), ("omega0",)),
    _out("P", 10, "N.m", "loop output (torque)", ("P",), ("P0",)),
    Var("der(beta)", 11, initial="calculated", unit="rad/s", derivative="beta", deps=("omega",),
        init_deps=("omega0",)),
    Var("der(omega)", 12, initial="calculated", unit="rad/s2", derivative="omega", deps=("P",),
        init_deps=("J_hat", "P0")),
    Var("der(P)", 13, initial="calculated", unit="N.m/s", derivative="P", deps=("u", "P"),
        init_deps=("u", "tau", "gain", "P0")),
]

CRASHY = ARM3 + [
    _param("crash_mode", 14, 0.0, None, "0 healthy; at crash_time 1 SIGSEGV, 2 abort(), 3 block in C, 4 _exit(3)"),
    _param("crash_time", 15, 0.5, "s", "simulation time of the crash"),
]

LINEAR = [
    TIME,
    Var("n", 1, type="UInt64", causality="structuralParameter", variability="tunable", start=2, min=1, max=8,
        description="number of states (set in configuration mode)"),
    _param("A", 2, [0.0, 1.0, -4.0, -0.8], None, "system matrix (n x n, row-major)", dims=("n", "n")),
    _param("B", 3, [0.0, 1.0], None, "input vector", dims=("n",)),
    _param("C", 4, [1.0, 0.0], None, "output vector", dims=("n",)),
    _param("D", 5, 0.0, None, "feedthrough"),
    _param("x0", 6, [0.0, 0.0], None, "initial state", variability="fixed", dims=("n",)),
    Var("u", 7, causality="input", start=0.0, description="input"),
    _out("x", 8, None, "state vector", ("x",), ("x0",), dims=("n",)),
    Var("der(x)", 9, initial="calculated", derivative="x", dims=("n",), description="der(state vector)",
        deps=("x", "u"), init_deps=("A", "B", "x0", "u", "k32")),
    _out("y", 10, None, "output C x + D k32 u", ("x", "u"), ("C", "D", "x0", "u", "k32")),
    Var("y32", 11, type="Float32", causality="output", initial="calculated", description="(float) y",
        deps=("x", "u"), init_deps=("C", "D", "x0", "u", "k32")),
    _param("k32", 12, 1.0, None, "gain on u (Float32)", type="Float32"),
    _param("mode", 13, 0, None, "unused Int32 parameter", type="Int32", variability="fixed"),
    _param("flag", 14, False, None, "unused Boolean parameter", type="Boolean", variability="fixed"),
]

SS = [
    TIME,
    Var("m", 1, type="UInt64", causality="structuralParameter", variability="tunable", start=2, min=1, max=8,
        description="number of inputs"),
    Var("n", 2, type="UInt64", causality="structuralParameter", variability="tunable", start=2, min=1, max=8,
        description="number of states"),
    Var("r", 3, type="UInt64", causality="structuralParameter", variability="tunable", start=2, min=1, max=8,
        description="number of outputs"),
    _param("A", 4, [0.0, 1.0, -4.0, -0.8], None, "system matrix (n x n)", dims=("n", "n")),
    _param("B", 5, [0.0, 0.0, 1.0, 0.5], None, "input matrix (n x m)", dims=("n", "m")),
    _param("C", 6, [1.0, 0.0, 0.0, 1.0], None, "output matrix (r x n)", dims=("r", "n")),
    _param("D", 7, [0.0, 0.0, 0.0, 0.0], None, "feedthrough matrix (r x m)", dims=("r", "m")),
    Var("u", 8, causality="input", start=[0.0, 0.0], description="inputs", dims=("m",)),
    Var("y", 9, causality="output", initial="calculated", description="outputs C x + D u", dims=("r",),
        deps=("x", "u"), init_deps=("C", "D", "x", "u")),
    Var("x", 10, initial="exact", start=[0.0, 0.0], description="state vector", dims=("n",)),
    Var("der(x)", 11, initial="calculated", derivative="x", dims=("n",), description="der(state vector)",
        deps=("x", "u"), init_deps=("A", "B", "x", "u")),
    _param("t_fatal", 12, 1e300, "s", "doStep returns fmi3Fatal for a step ending after this time"),
    _param("t_error", 13, 1e300, "s", "doStep returns fmi3Error for a step ending after this time"),
]

STATIC = [
    TIME,
    Var("u", 1, causality="input", start=0.0, description="continuous input"),
    Var("ud", 2, causality="input", variability="discrete", start=0.0, description="discrete input"),
    _param("k", 3, 2.5, None, "gain"),
    _param("c", 4, 0.5, None, "offset"),
    _out("y", 5, None, "k u + c", ("u",), ("u", "k", "c")),
    _out("yd", 6, None, "the discrete input", ("ud",), ("ud",), variability="discrete"),
]

OSC = [
    TIME,
    Var("pos", 1, causality="output", initial="exact", start=1.0, unit="m", description="position",
        deps=("pos",)),
    Var("vel", 2, causality="output", initial="approx", start=0.0, unit="m/s", description="velocity",
        deps=("vel",), init_deps=()),
    Var("der(pos)", 3, initial="calculated", unit="m/s", derivative="pos", deps=("vel",), init_deps=("vel",)),
    Var("der(vel)", 4, initial="calculated", unit="m/s2", derivative="vel", deps=("pos", "vel"),
        init_deps=("pos", "vel", "w", "zeta")),
    _param("w", 5, 2.0, None, "natural angular frequency [rad/s]"),
    _param("zeta", 6, 0.1, None, "damping ratio"),
    _param("dd_bug", 7, 0.0, None, "1: the directional derivatives of the outputs are wrongly 0"),
]

MODELS = {
    "ss": dict(variables=SS, versions=(3,), event_indicators=(), stop_time=2.0, step=0.01, tolerance=1e-6,
               description="state space with arrays sized by the structural parameters m, n, r"),
    "static": dict(variables=STATIC, versions=(2, 3), event_indicators=(), stop_time=1.0, step=0.01,
                   tolerance=1e-6, description="static plant (no states) with a discrete input"),
    "osc": dict(variables=OSC, versions=(2, 3), event_indicators=(), stop_time=5.0, step=0.01, tolerance=1e-6,
                directional=True,
                description="damped oscillator without inputs, settable initial states"),
    "ball": dict(variables=BALL, versions=(2, 3), event_indicators=("z",), stop_time=3.0, step=0.01,
                 tolerance=1e-6, description="bouncing ball with a state event, a time event and an input"),
    "arm3": dict(variables=ARM3, versions=(2, 3), event_indicators=(), stop_time=1.0, step=0.001,
                 tolerance=1e-6, description="third-order linear plant (pressure-loop lag, double integrator)",),
    "crashy": dict(variables=CRASHY, versions=(2, 3), event_indicators=(), stop_time=1.0, step=0.001,
                   tolerance=1e-6, description="arm3 that segfaults, aborts, blocks or exits in doStep",
                   interfaces=("cs",)),
    "linear": dict(variables=LINEAR, versions=(3,), event_indicators=(), stop_time=10.0, step=0.01,
                   tolerance=1e-6, description="linear state space x' = A x + B k32 u with structural size n"),
}

# base-unit exponents of the units used above
UNITS = {
    "s": dict(s=1), "m": dict(m=1), "m/s": dict(m=1, s=-1), "m/s2": dict(m=1, s=-2),
    "V": dict(kg=1, m=2, s=-3, A=-1), "kg.m2": dict(kg=1, m=2), "N.m/V": dict(s=1, A=1),
    "rad": dict(rad=1), "rad/s": dict(rad=1, s=-1), "rad/s2": dict(rad=1, s=-2),
    "N.m": dict(kg=1, m=2, s=-2), "N.m/s": dict(kg=1, m=2, s=-3),
}

FMI2_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean"}


# --------------------------------------------------------------------------------------------- helpers

def _c_name(name: str) -> str:
    return re.sub(r"\W", "_", name).strip("_")


def _fmt(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return " ".join(_fmt(v) for v in value)
    return repr(value)


def _c_value(value) -> str:
    if isinstance(value, bool):   # the model files keep a Boolean as a double
        return "1" if value else "0"
    if isinstance(value, (list, tuple)):
        return "{" + ", ".join(_c_value(v) for v in value) + "}"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _header(model: str) -> str:
    """model_vars.h: the value references and start values of the spec (the model file dispatches on
    the value references itself)."""
    lines = [f'/* generated by tests/c_fmus.py from the spec of model "{model}": do not edit */',
             "#ifndef MODEL_VARS_H", "#define MODEL_VARS_H", ""]
    variables = MODELS[model]["variables"]
    for v in variables:
        lines.append(f"#define VR_{_c_name(v.name)} {v.vr}u")
    for v in variables:
        if v.start is not None:
            lines.append(f"#define START_{_c_name(v.name)} {_c_value(v.start)}")
    return "\n".join(lines + ["", "#endif", ""])


def _initial_unknowns(variables):
    """The set FMPy's validation expects: outputs, calculated parameters, states and derivatives with
    initial approx/calculated (in the order of the variables)."""
    by_name = {v.name: v for v in variables}
    wanted = set()
    for v in variables:
        if v.causality == "output" and v.initial in ("approx", "calculated"):
            wanted.add(v.name)
        if v.causality == "calculatedParameter":
            wanted.add(v.name)
        if v.derivative:
            for w in (v, by_name[v.derivative]):
                if w.initial in ("approx", "calculated"):
                    wanted.add(w.name)
    return [v for v in variables if v.name in wanted]


def _units_xml(variables) -> list[str]:
    used = sorted({v.unit for v in variables if v.unit})
    if not used:
        return []
    out = ["  <UnitDefinitions>"]
    for u in used:
        base = " ".join(f'{k}="{e}"' for k, e in UNITS[u].items())
        out.append(f'    <Unit name={quoteattr(u)}><BaseUnit {base}/></Unit>')
    out.append("  </UnitDefinitions>")
    return out


def _attrs(**kw) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None)


def _model_description(model: str, version: int, guid: str, interfaces) -> str:
    spec = MODELS[model]
    variables = spec["variables"]
    by_name = {v.name: v for v in variables}
    exp = _attrs(startTime="0.0", stopTime=repr(spec["stop_time"]), tolerance=repr(spec["tolerance"]),
                 stepSize=repr(spec["step"]))
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    if version == 2:
        index = {v.name: i + 1 for i, v in enumerate(variables)}
        head = _attrs(fmiVersion="2.0", modelName=model, guid=guid, description=spec["description"],
                      generationTool=GENERATION_TOOL, variableNamingConvention="structured",
                      numberOfEventIndicators=len(spec["event_indicators"]))
        lines.append(f"<fmiModelDescription{head}>")
        common = _attrs(modelIdentifier=model, canGetAndSetFMUstate="true",
                        canNotUseMemoryManagementFunctions="true")
        dd = ' providesDirectionalDerivative="true"' if spec.get("directional") else ""
        if "me" in interfaces:
            lines.append(f'  <ModelExchange{common} completedIntegratorStepNotNeeded="true"{dd}/>')
        if "cs" in interfaces:
            lines.append(f'  <CoSimulation{common} canHandleVariableCommunicationStepSize="true"/>')
        lines += _units_xml(variables)
        lines.append(f"  <DefaultExperiment{exp}/>")
        lines.append("  <ModelVariables>")
        for v in variables:
            assert not v.dims, "FMI 2 has no arrays"
            sv = _attrs(name=v.name, valueReference=v.vr, description=v.description or None, causality=v.causality,
                        variability=v.variability, initial=v.initial)
            ta = _attrs(start=None if v.start is None else _fmt(v.start), unit=v.unit,
                        derivative=index[v.derivative] if v.derivative else None, min=v.min, max=v.max)
            lines.append(f"    <!-- index {index[v.name]} -->")
            lines.append(f"    <ScalarVariable{sv}><{FMI2_TYPES[v.type]}{ta}/></ScalarVariable>")
        lines.append("  </ModelVariables>")

        def unknown(v, deps):
            d = None if deps is None else " ".join(str(index[n]) for n in deps)
            return f"      <Unknown{_attrs(index=index[v.name], dependencies=d)}/>"

        lines.append("  <ModelStructure>")
        outputs = [v for v in variables if v.causality == "output"]
        if outputs:
            lines += ["    <Outputs>"] + [unknown(v, v.deps) for v in outputs] + ["    </Outputs>"]
        derivatives = [v for v in variables if v.derivative]
        if derivatives:
            lines += ["    <Derivatives>"] + [unknown(v, v.deps) for v in derivatives] + ["    </Derivatives>"]
        initial = _initial_unknowns(variables)
        if initial:
            lines += (["    <InitialUnknowns>"] + [unknown(v, v.init_deps) for v in initial]
                      + ["    </InitialUnknowns>"])
        lines.append("  </ModelStructure>")
    else:
        head = _attrs(fmiVersion="3.0", modelName=model, instantiationToken=guid, description=spec["description"],
                      generationTool=GENERATION_TOOL, variableNamingConvention="structured")
        lines.append(f"<fmiModelDescription{head}>")
        common = _attrs(modelIdentifier=model, canGetAndSetFMUState="true")
        dd = ' providesDirectionalDerivatives="true"' if spec.get("directional") else ""
        if "me" in interfaces:
            lines.append(f'  <ModelExchange{common} needsCompletedIntegratorStep="false"{dd}/>')
        if "cs" in interfaces:
            lines.append(f'  <CoSimulation{common} canHandleVariableCommunicationStepSize="true"'
                         f' hasEventMode="false"/>')
        lines += _units_xml(variables)
        lines.append(f"  <DefaultExperiment{exp}/>")
        lines.append("  <ModelVariables>")
        for v in variables:
            a = _attrs(name=v.name, valueReference=v.vr, description=v.description or None, causality=v.causality,
                       variability=v.variability, initial=v.initial,
                       unit=v.unit if v.type.startswith("Float") else None,
                       start=None if v.start is None else _fmt(v.start),
                       derivative=by_name[v.derivative].vr if v.derivative else None, min=v.min, max=v.max)
            if v.dims:
                dims = "".join(f'<Dimension valueReference="{by_name[d].vr}"/>' for d in v.dims)
                lines.append(f"    <{v.type}{a}>{dims}</{v.type}>")
            else:
                lines.append(f"    <{v.type}{a}/>")
        lines.append("  </ModelVariables>")

        def unknown(tag, v, deps):
            d = None if deps is None else " ".join(str(by_name[n].vr) for n in deps)
            return f"    <{tag}{_attrs(valueReference=v.vr, dependencies=d)}/>"

        lines.append("  <ModelStructure>")
        lines += [unknown("Output", v, v.deps) for v in variables if v.causality == "output"]
        lines += [unknown("ContinuousStateDerivative", v, v.deps) for v in variables if v.derivative]
        lines += [unknown("InitialUnknown", v, v.init_deps) for v in _initial_unknowns(variables)]
        lines += [f'    <EventIndicator valueReference="{by_name[n].vr}"/>' for n in spec["event_indicators"]]
        lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


def fmpy_include_dir() -> pathlib.Path:
    import fmpy

    d = pathlib.Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi3Functions.h").is_file():
        raise RuntimeError(f"FMI headers not found in {d} (they are shipped with FMPy)")
    return d


def _gcc() -> str:
    gcc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("gcc")
    if gcc is None:
        raise RuntimeError("gcc was not found on PATH: the C test FMUs of tests/c_fmus.py are compiled by the "
                           "test suite and need a C compiler (install gcc, or set CC).")
    return gcc


#: the project's FMI framework (fmu/c/fmi_instance.[ch] and its fmi2/fmi3 shims), under every model:
#: its model file plus <model>_fmi_model.h, which goes in as fmi_model.h
PROJECT_C_DIR = SRC_DIR.parents[1] / "fmu" / "c"


def _included(path: pathlib.Path) -> list[pathlib.Path]:
    """The files of SRC_DIR that ``path`` includes with quotes (arm3.c includes arm3_plant.h), recursively."""
    out = []
    for name in re.findall(r'^\s*#\s*include\s+"([^"]+)"', path.read_text(), re.M):
        f = SRC_DIR / name
        if f.is_file() and f not in out:
            out += [f] + [g for g in _included(f) if g not in out]
    return out


def _files(model: str, version: int) -> tuple[dict[str, pathlib.Path], list[str]]:
    """The files of a build (name in the build directory -> source file) and the names compiled
    (the framework's and the model file; crashy.c includes arm3.c)."""
    files = {f"fmi{version}_functions.c": PROJECT_C_DIR / f"fmi{version}_functions.c",
             "fmi_instance.c": PROJECT_C_DIR / "fmi_instance.c",
             "fmi_instance.h": PROJECT_C_DIR / "fmi_instance.h",
             "fmi_model.h": SRC_DIR / f"{model}_fmi_model.h"}
    files[f"{model}.c"] = SRC_DIR / f"{model}.c"
    compiled = [n for n in files if n.endswith(".c")]
    for f in list(files.values()):
        for g in _included(f):
            files.setdefault(g.name, g)
    return files, compiled


def _digest(model: str, version: int) -> str:
    h = hashlib.sha256()
    for name, p in sorted(_files(model, version)[0].items()):
        h.update(name.encode())
        h.update(p.read_bytes())
    h.update(_header(model).encode())
    h.update(" ".join(CFLAGS).encode())
    return h.hexdigest()[:16]


def _compile(model: str, version: int, guid: str, build_dir: pathlib.Path) -> pathlib.Path:
    """Compile the shared library once per (model, version, sources); returns its path."""
    key = _digest(model, version)
    so = build_dir / f"{model}{version}_{key}.so"
    if so.is_file():
        return so
    build_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=build_dir) as tmp:
        tmp = pathlib.Path(tmp)
        # copies in one folder: a quoted #include looks beside the including file first, and fmu/c
        # has the plant's fmi_model.h
        files, compiled = _files(model, version)
        for name, src in files.items():
            shutil.copyfile(src, tmp / name)
        (tmp / "model_vars.h").write_text(_header(model))
        out = tmp / "model.so"
        cmd = [_gcc(), *CFLAGS, f"-I{tmp}", f"-I{fmpy_include_dir()}", f'-DMODEL_GUID="{guid}"',
               *(str(tmp / n) for n in compiled), "-o", str(out), "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"compiling the test FMU {model} (FMI {version}) failed:\n{' '.join(cmd)}\n{r.stderr}")
        os.replace(out, so)
    return so


def build_test_fmu(model: str, fmi_version: int, out_dir, interfaces=("me", "cs")) -> pathlib.Path:
    """Compile the C model ``model`` for FMI ``fmi_version`` and zip it into ``out_dir``.

    ``interfaces``: ("me", "cs") for both, ("me",) for an ME-only FMU (no CoSimulation element in the
    XML), ("cs",) for a CS-only one. Returns the path of the .fmu
    (``<model>_fmi<version>[_me|_cs].fmu``)."""
    if model not in MODELS:
        raise ValueError(f"unknown test model {model!r} (known: {', '.join(MODELS)})")
    if fmi_version not in MODELS[model]["versions"]:
        raise ValueError(f"model {model!r} exists for FMI {MODELS[model]['versions']}, not {fmi_version}")
    interfaces = tuple(sorted(set(interfaces)))
    allowed = MODELS[model].get("interfaces", ("me", "cs"))
    if not interfaces or not set(interfaces) <= set(allowed):
        raise ValueError(f"interfaces of the test model {model!r} must be a non-empty subset of {allowed!r}, "
                         f"got {interfaces!r}")
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    key = _digest(model, fmi_version)
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"pneumo-cosim/test-fmu/{model}/{fmi_version}/{key}")) + "}"
    so = _compile(model, fmi_version, guid, out_dir / "_build")
    suffix = "" if len(interfaces) == 2 else "_" + interfaces[0]
    fmu = out_dir / f"{model}_fmi{fmi_version}{suffix}.fmu"
    xml = _model_description(model, fmi_version, guid, interfaces)
    tmp = fmu.with_name(fmu.name + f".{os.getpid()}.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("modelDescription.xml", xml)
        zf.write(so, f"binaries/{PLATFORM[fmi_version]}/{model}.so")
    os.replace(tmp, fmu)
    return fmu


def simulate_linear_n(path, n, fmi_type, start_values, **kw):
    """Simulate the linear FMU with the structural parameter n != 2.

    FMPy 0.3.32's simulate_fmu has no configuration mode and sizes arrays from the XML start of n,
    so: patch the shapes (and the number of states) in the model description, instantiate, set n
    in configuration mode, then hand the instance and the description to simulate_fmu."""
    from fmpy import extract, read_model_description, simulate_fmu
    from fmpy.simulation import instantiate_fmu

    md = read_model_description(path)
    for var in md.modelVariables:
        if var.dimensions:
            var.shape = tuple(n for _ in var.dimensions)
    md.numberOfContinuousStates = n
    vr_n = next(v.valueReference for v in md.modelVariables if v.name == "n")
    unzipdir = extract(path)
    fmu = instantiate_fmu(unzipdir, md, fmi_type)
    try:
        fmu.enterConfigurationMode()
        fmu.setUInt64([vr_n], [n])
        fmu.exitConfigurationMode()
        return simulate_fmu(unzipdir, model_description=md, fmu_instance=fmu, fmi_type=fmi_type,
                            start_values=start_values, **kw)
    finally:
        fmu.freeInstance()
        shutil.rmtree(unzipdir, ignore_errors=True)


# -------------------------------------------------------------------------------------------- fixtures

def c_fmu_dir(tmp_path_factory) -> pathlib.Path:
    """The shared build directory of the session (the fixtures depend on tmp_path_factory only, so
    that a test module needs to import just the fixtures it uses)."""
    return tmp_path_factory.getbasetemp() / "c_fmus"


def _fixture(model, version, interfaces):
    @pytest.fixture(scope="session")
    def f(tmp_path_factory):
        return build_test_fmu(model, version, c_fmu_dir(tmp_path_factory), interfaces)
    f.__doc__ = f"{model} (FMI {version}, {' + '.join(i.upper() for i in interfaces)}) built by build_test_fmu"
    return f


ball2 = _fixture("ball", 2, ("me", "cs"))
ball3 = _fixture("ball", 3, ("me", "cs"))
ball2_me = _fixture("ball", 2, ("me",))
ball3_me = _fixture("ball", 3, ("me",))
arm3_2 = _fixture("arm3", 2, ("me", "cs"))
arm3_3 = _fixture("arm3", 3, ("me", "cs"))
arm3_2_me = _fixture("arm3", 2, ("me",))
arm3_3_me = _fixture("arm3", 3, ("me",))
crashy2 = _fixture("crashy", 2, ("cs",))
linear3 = _fixture("linear", 3, ("me", "cs"))
linear3_me = _fixture("linear", 3, ("me",))
ss3 = _fixture("ss", 3, ("me", "cs"))
static2 = _fixture("static", 2, ("me", "cs"))
static3 = _fixture("static", 3, ("me", "cs"))
osc2 = _fixture("osc", 2, ("me", "cs"))
osc3 = _fixture("osc", 3, ("me", "cs"))
