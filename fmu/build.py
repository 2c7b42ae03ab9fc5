"""Build FMUs of the pneumatic plant.

Three kinds are produced from the CasADi model in :mod:`models.plant`:

* FMI 2.0 Co-Simulation and FMI 3.0 Co-Simulation: CasADi generates C code of the right-hand
  side ``f``, its Jacobian ``df/dz`` and the outputs ``h``; a hand-written FMI wrapper
  (``fmu/c/fmi2_cs.c`` or ``fmu/c/fmi3_cs.c``) integrates it over each communication step with the
  Rosenbrock solver of ``fmu/c/plant_solver.c``: by default the L-stable order-4 method of
  Hairer's ros4.f (``solver="ros4l"``: three evaluations of f per step), or RODAS4 (``"rodas4"``,
  the method before issue 15: six), or the Rosenbrock-W methods ROS3PW / ROS34PW2 with the
  Jacobian kept over steps (``"ra3pw"``, ``"ra34pw2"``: cheaper, order 3, about 1e-6 relative error
  at the end-stop impacts); see fmu/c/plant_solver.h.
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
from xml.sax.saxutils import quoteattr

import casadi as ca
import numpy as np

from models.parameters import PAPER_PARAMETERS, PLANT_PARAMETERS, ParameterSet

from .errors import FmuBuildError

C_DIR = Path(__file__).resolve().parent / "c"
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
# -std=c99: the shipped sources are strict C99 (tests/test_fmu_hygiene.py compiles them with
# -pedantic-errors); -fvisibility=hidden: only the fmi2*/fmi3* functions, which the FMI headers mark
# visibility("default"), are exported, so two FMUs in one process cannot bind each other's
# internals (plant_*, core_*, CasADi's evaluate/start).
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden"]
BUILD_FORMAT = 4  # bump to invalidate caches when the layout of the archive changes

MODEL_NAME = "pneumo_plant"
IDENTIFIERS = {(2, "cs"): "pneumo_plant_cs2", (3, "cs"): "pneumo_plant_cs3", (3, "me"): "pneumo_plant_me3"}
PLATFORM_DIR = {2: "linux64", 3: "x86_64-linux"}

# Default tolerances of the Co-Simulation solver, on the scaled states (pressures in 1e5 Pa,
# temperatures in 300 K). Chosen so that trajectories match models.simulate to 1e-6 (see
# tests/test_fmu_accuracy.py) at a cost of about one internal step per 1/9100 s doStep.
DEFAULT_RTOL = 1e-8
DEFAULT_ATOL = 1e-8
DEFAULT_MAX_STEPS = 100000

#: Integration methods of the CS FMUs (``build_fmu(solver=...)``; see fmu/c/plant_solver.h), with
#: their PLANT_SOLVER numbers and the names the modelDescription.xml uses.
SOLVERS = {"ros4l": (4, "ROS4 L-stable Rosenbrock"), "rodas4": (0, "RODAS4 Rosenbrock"),
           "ra3pw": (1, "ROS3PW Rosenbrock-W"), "ra34pw2": (2, "ROS34PW2 Rosenbrock-W")}
DEFAULT_SOLVER = "ros4l"

#: Number of real (non-cached) builds done by this process, for tests and diagnostics.
BUILD_COUNT = 0

_CS_COMMON = ["cs_instance.c", "plant_core.c", "plant_solver.c", "plant_model.c"]
_CS_SOURCES = {2: ["fmi2_cs.c", *_CS_COMMON], 3: ["fmi3_cs.c", *_CS_COMMON]}
_CS_HEADERS = ["cs_instance.h", "plant_core.h", "plant_solver.h", "plant_model.h", "plant_config.h",
               "glibc_compat.h"]
GLIBC_COMPAT = "glibc_compat.h"

#: Relative tolerance written to the DefaultExperiment: the CS solver's default (so a master that
#: passes it changes nothing) and, for Model Exchange, what keeps an importing tool's variable-step
#: integrator within about 1e-6 of the reference (FMPy's default 1e-5 gives 1e-4 relative error).
EXPERIMENT_TOLERANCE = 1e-8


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


def _hash_inputs(v: int, kind: str, params: ParameterSet, solver: str = DEFAULT_SOLVER) -> str:
    h = hashlib.sha256()
    h.update(f"format={BUILD_FORMAT};v={v};kind={kind};flags={' '.join(CFLAGS)};".encode())
    if kind == "cs":
        h.update(f"solver={solver};".encode())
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
              out: str | os.PathLike | None = None, cache_dir: str | os.PathLike | None = None,
              solver: str | None = None) -> Path:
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
    solver : str, optional
        Integration method of the Co-Simulation FMUs, one of :data:`SOLVERS` (default
        :data:`DEFAULT_SOLVER`); ignored for Model Exchange.
    """
    global BUILD_COUNT
    v, kind = _check_args(fmi_version, kind)
    params = params or ParameterSet.paper()
    if not isinstance(params, ParameterSet):
        raise ValueError(f"params must be a ParameterSet, got {type(params).__name__}")
    if out is not None and Path(out).suffix != ".fmu":
        raise ValueError(f"output file '{out}' must end in .fmu")
    solver = DEFAULT_SOLVER if solver is None else solver
    if solver not in SOLVERS:
        raise ValueError(f"solver = {solver!r}: use one of {', '.join(map(repr, SOLVERS))}")
    ident = IDENTIFIERS[(v, kind)]
    key = _hash_inputs(v, kind, params, solver)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    cached = cache / key[:20] / f"{ident}.fmu"
    if not cached.exists():
        guid = "{" + str(uuid.UUID(key[:32])) + "}"
        with tempfile.TemporaryDirectory(prefix="pneumo_fmu_") as tmp:
            if kind == "cs":
                data = _build_cs(v, ident, guid, params, Path(tmp), solver)
            else:
                data = _build_me3(ident, guid, params, Path(tmp))
        _write_output(cached, data)
        BUILD_COUNT += 1
    if out is None:
        return cached
    out = Path(out)
    if out.resolve() != cached.resolve():
        _write_output(out, cached.read_bytes())
    return out


def _write_output(path: Path, data: bytes) -> Path:
    """Write ``path`` atomically with the mode an ordinary ``open()`` would give (0666 less the
    umask): ``tempfile.mkstemp`` creates 0600 files, which other users and tools could not read."""
    import tempfile as _tf

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _tf.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def default_fmu_path() -> Path:
    """The master's built-in plant: FMI 2.0 Co-Simulation FMU of the paper parameters."""
    return build_fmu(2, "cs")


# --------------------------------------------------------------------------------------------
# shared metadata


def _num(x: float) -> str:
    return repr(float(x))


#: Lower bounds of the start values by state name: absolute pressures and temperatures are > 0
#: (the model divides by them and takes their logarithms).
_STATE_MIN = {"p_a": 0.0, "p_b": 0.0, "T_a": 0.0, "T_b": 0.0}


def _state_bounds(name: str) -> tuple[float | None, float | None]:
    lo = _STATE_MIN.get(name)
    return (None if lo is None else float(np.nextafter(lo, np.inf))), None


def _variables(params: ParameterSet):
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


def _units(*lists) -> list[str]:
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
            raise FmuBuildError(f"unit '{unit}': unknown symbol '{tok}'; add it to fmu.build._SYMBOLS")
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


def _unit_definitions(units, indent: str = "  ") -> str:
    rows = []
    for u in units:
        exps = base_unit(u)
        attrs = "".join(f' {b}="{exps[b]}"' for b in _BASE if b in exps)
        rows.append(f"{indent}  <Unit name={quoteattr(u)}>\n{indent}    <BaseUnit{attrs}/>\n{indent}  </Unit>\n")
    return f"{indent}<UnitDefinitions>\n" + "".join(rows) + f"{indent}</UnitDefinitions>\n"


def _der_unit(unit: str) -> str:
    """Unit of the time derivative of a quantity in ``unit``."""
    if unit in ("1", ""):
        return "1/s"
    if unit.endswith("/s"):
        return unit + "2"
    return f"{unit}/s"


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


def _with_glibc_compat(c_text: str) -> str:
    """Generated C with the glibc symbol-version bindings (fmu/c/glibc_compat.h) after <math.h>."""
    return "#include <math.h>\n#include \"" + GLIBC_COMPAT + "\"\n" + c_text


def output_dependencies(model) -> dict:
    """Structural dependencies of the outputs ``y = h(z, u, p)`` from CasADi's Jacobian sparsity.

    Returns ``{"u": [bool per output], "z": [[state indices] per output], "p": [[parameter
    indices] per output]}``: ``u`` says which outputs have direct feedthrough from the valve input.
    """
    z, u, p, y = model.expr["z"], model.expr["u"], model.expr["p"], model.expr["y"]

    def rows(wrt):
        sp = ca.jacobian(y, wrt).sparsity()
        out = [[] for _ in range(y.numel())]
        for r, c in zip(*sp.get_triplet()):
            out[r].append(c)
        return [sorted(set(x)) for x in out]

    return {"u": [bool(r) for r in rows(u)], "z": rows(z), "p": rows(p)}


def _plant_p_index() -> list[int]:
    """Positions of the PLANT_PARAMETERS in the model's full parameter vector."""
    full = [q.name for q in PAPER_PARAMETERS]
    return [full.index(q.name) for q in PLANT_PARAMETERS]


# --------------------------------------------------------------------------------------------
# Co-Simulation (FMI 2.0 and 3.0)


def _plant_only(model, exprs):
    """``exprs`` with the full parameter vector replaced by the plant parameters only.

    The controller settings (kp, dp_command_gain, control_rate) are not FMU variables; if an
    equation ever used one, the FMU would silently freeze it, so that is refused."""
    p = model.expr["p"]
    idx = _plant_p_index()
    pp = ca.SX.sym("p", len(idx))
    full = [ca.SX(0)] * p.numel()
    for j, i in enumerate(idx):
        full[i] = pp[j]
    others = [i for i in range(p.numel()) if i not in idx]
    for e in exprs:
        for i in others:
            if ca.depends_on(e, p[i]):
                raise FmuBuildError(f"the plant equations use the controller setting "
                                    f"'{PAPER_PARAMETERS[i].name}'; give it role='plant' in "
                                    "models/parameters.py to export it")
    return pp, ca.substitute(list(exprs), [p], [ca.vertcat(*full)])


def _generate_model_code(model, src: Path) -> dict:
    z, u = model.expr["z"], model.expr["u"]
    jac = ca.densify(ca.jacobian(model.expr["zdot"], z))
    p, (zdot, jac, y) = _plant_only(model, [model.expr["zdot"], jac, model.expr["y"]])
    # Everything that depends only on (u, p) -- constant over a communication step -- is computed
    # once per step by plant_pre; plant_f / plant_fj then evaluate only the state-dependent part.
    # Of those (u, p) terms, the ones that depend on p only are computed by plant_ppre, once per
    # parameter change (the solver keeps them with the parameters they belong to).
    (ef, ej), syms, pars = ca.extract_parametric([zdot, jac], ca.vertcat(u, p))
    c = ca.vertcat(*syms) if syms else ca.SX.sym("c0", 0)
    cexpr = ca.vertcat(*pars) if pars else ca.SX(0, 1)
    (cexpr,), dsyms, dpars = ca.extract_parametric([cexpr], p)
    d = ca.vertcat(*dsyms) if dsyms else ca.SX.sym("d0", 0)
    dexpr = ca.vertcat(*dpars) if dpars else ca.SX(0, 1)
    opts = {"cse": True}
    # the outputs one by one as well (plant_y<i>), so that reading a few outputs costs only those
    # few; plant_h gives them all at once
    ny = int(y.numel())
    funcs = [ca.Function("plant_ppre", [p], [dexpr], opts),
             ca.Function("plant_pre", [u, d, p], [cexpr], opts),
             ca.Function("plant_f", [z, c, u, p], [ef], opts),
             ca.Function("plant_fj", [z, c, u, p], [ef, ej], opts),
             ca.Function("plant_h", [z, u, p], [y], opts)]
    funcs += [ca.Function(f"plant_y{i}", [z, u, p], [y[i]], opts) for i in range(ny)]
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
    text = (src / "plant_model.c").read_text()
    table = ("\n/* pneumo-cosim: the single-output functions by output index (plant_core.c) */\n"
             "typedef int (*plant_y_fn)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);\n"
             f"const plant_y_fn plant_y_table[{ny}] = {{{', '.join(f'plant_y{i}' for i in range(ny))}}};\n")
    text = text.replace("#ifdef __cplusplus\n} /* extern \"C\" */", table + "#ifdef __cplusplus\n} /* extern \"C\" */", 1)
    if "plant_y_table" not in text:
        raise FmuBuildError("cannot add the output table to CasADi's generated code (its layout changed)")
    (src / "plant_model.c").write_text(_with_glibc_compat(text))
    return {"nc": int(c.numel()), "nd": int(d.numel()),
            "sz_w": max(f.sz_w() for f in funcs), "sz_iw": max(f.sz_iw() for f in funcs),
            "sz_arg": max(f.sz_arg() for f in funcs), "sz_res": max(f.sz_res() for f in funcs)}


_BIG = 1.7976931348623157e308  # DBL_MAX: "no bound" in the C range tables


def _config_header(model, trim, params, guid, sizes, pars, starts, solver: str = DEFAULT_SOLVER) -> str:
    def arr(vals):
        return "{" + ", ".join(_num(v) for v in vals) + "}"

    def strs(vals):
        return "{" + ", ".join(f'"{v}"' for v in vals) + "}"

    names = [r[0] for r in pars]
    x0 = [trim.x_si[s.name] for s in model.states]
    lo = [(-_BIG if r[4] is None else r[4]) for r in pars]
    hi = [(_BIG if r[5] is None else r[5]) for r in pars]
    xlo = [(-_BIG if r[4] is None else r[4]) for r in starts]
    xhi = [(_BIG if r[5] is None else r[5]) for r in starts]
    return f"""/* plant_config.h -- generated by fmu/build.py; do not edit. */
#ifndef PNEUMO_PLANT_CONFIG_H
#define PNEUMO_PLANT_CONFIG_H
#define PLANT_NX {model.nx}
#define PLANT_NP {len(pars)}
#define PLANT_NY {len(model.output_names)}
#define PLANT_NC {sizes['nc']}
#define PLANT_ND {sizes['nd']}
#define PLANT_SZ_W {sizes['sz_w']}
#define PLANT_SZ_IW {sizes['sz_iw']}
#define PLANT_SZ_ARG {sizes['sz_arg']}
#define PLANT_SZ_RES {sizes['sz_res']}
#define PLANT_GUID "{guid}"
#define PLANT_SOLVER {SOLVERS[solver][0]} /* {solver}: see plant_solver.h */
#define PLANT_U_DEFAULT {_num(trim.u)}
#define PLANT_RTOL_DEFAULT {_num(DEFAULT_RTOL)}
#define PLANT_ATOL_DEFAULT {_num(DEFAULT_ATOL)}
#define PLANT_TOL_MIN {_num(SOLVER_TOL_MIN)}
#define PLANT_TOL_MAX {_num(SOLVER_TOL_MAX)}
#define PLANT_MAX_STEPS_DEFAULT {DEFAULT_MAX_STEPS}
#define PLANT_I_P_SUPPLY {names.index('p_supply')}
#define PLANT_I_P_ATM {names.index('p_atm')}
/* plant parameters in the order of models.parameters.PLANT_PARAMETERS, with their declared
   [min, max] (modelDescription.xml) and whether they are fixed */
static const double PLANT_P_DEFAULT[PLANT_NP] = {arr(r[3] for r in pars)};
static const double PLANT_P_MIN[PLANT_NP] = {arr(lo)};
static const double PLANT_P_MAX[PLANT_NP] = {arr(hi)};
static const int PLANT_P_FIXED[PLANT_NP] = {{{', '.join('1' if r[6] else '0' for r in pars)}}};
static const char *const PLANT_P_NAME[PLANT_NP] = {strs(names)};
static const char *const PLANT_P_UNIT[PLANT_NP] = {strs(r[1] for r in pars)};
/* start state in SI ({', '.join(model.state_names)}): trim at beta = {params['beta_mid_counts']:g} counts */
static const double PLANT_X0_DEFAULT[PLANT_NX] = {arr(x0)};
static const double PLANT_X0_MIN[PLANT_NX] = {arr(xlo)};
static const double PLANT_X0_MAX[PLANT_NX] = {arr(xhi)};
static const char *const PLANT_X_NAME[PLANT_NX] = {strs(model.state_names)};
/* state scaling z = x_SI / scale */
static const double PLANT_SCALE[PLANT_NX] = {arr(model.scale)};
#endif
"""


SOLVER_TOL_MIN, SOLVER_TOL_MAX = 1e-15, 0.1


def _minmax(lo, hi) -> str:
    return (f' min="{_num(lo)}"' if lo is not None else "") + (f' max="{_num(hi)}"' if hi is not None else "")


def _cs_model_description(v: int, ident: str, guid: str, model, trim, outputs, pars, starts,
                          solver: str = DEFAULT_SOLVER) -> str:
    """modelDescription.xml of the Co-Simulation FMUs (layout of fmu/c/plant_core.h)."""
    units = _units([("u", "V")], outputs, pars, starts, [("tol", "1")], [("t", "s")])
    method = SOLVERS[solver][1]
    solver = [("solver_rtol", "1", f"relative tolerance of the {method} solver on the scaled states",
               DEFAULT_RTOL, 3000),
              ("solver_atol", "1", f"absolute tolerance of the {method} solver on the scaled states "
               "(pressures in 1e5 Pa, temperatures in 300 K)", DEFAULT_ATOL, 3001)]
    u_desc = "servovalve voltage (held constant over each communication step)"
    step = 1.0 / 9100.0
    desc = ("Pneumatic servo-actuator arm after Bobrow & Jabbari: CasADi-generated model, "
            f"{method} integration with error control in each communication step")
    deps = output_dependencies(model)
    nx = model.nx
    experiment = (f'  <DefaultExperiment startTime="0" stopTime="2" tolerance="{_num(EXPERIMENT_TOLERANCE)}" '
                  f'stepSize="{_num(step)}"/>\n')
    if v == 2:
        rows = []  # (xml, kind) with kind in input/output/param/start/solver
        rows.append(("    <ScalarVariable name=\"u_valve\" valueReference=\"1\" causality=\"input\" "
                     f"variability=\"continuous\" description={quoteattr(u_desc)}>\n"
                     f"      <Real unit=\"V\" start=\"{_num(trim.u)}\"/>\n    </ScalarVariable>\n", "input"))
        for i, (name, unit, d) in enumerate(outputs):
            rows.append((f"    <ScalarVariable name={quoteattr(name)} valueReference=\"{100 + i}\" "
                         f"causality=\"output\" variability=\"continuous\" initial=\"calculated\" "
                         f"description={quoteattr(d)}>\n      <Real unit={quoteattr(unit)}/>\n"
                         "    </ScalarVariable>\n", "output"))
        for i, (name, unit, d, val, lo, hi, fixed) in enumerate(pars):
            rows.append((f"    <ScalarVariable name={quoteattr(name)} valueReference=\"{1000 + i}\" "
                         f"causality=\"parameter\" variability=\"{'fixed' if fixed else 'tunable'}\" "
                         f"initial=\"exact\" description={quoteattr(d)}>\n"
                         f"      <Real unit={quoteattr(unit)} start=\"{_num(val)}\"{_minmax(lo, hi)}/>\n"
                         "    </ScalarVariable>\n", "param"))
        for i, (name, unit, d, val, lo, hi) in enumerate(starts):
            rows.append((f"    <ScalarVariable name={quoteattr(name)} valueReference=\"{2000 + i}\" "
                         f"causality=\"parameter\" variability=\"fixed\" initial=\"exact\" "
                         f"description={quoteattr(d)}>\n"
                         f"      <Real unit={quoteattr(unit)} start=\"{_num(val)}\"{_minmax(lo, hi)}/>\n"
                         "    </ScalarVariable>\n", "start"))
        for name, unit, d, val, vr in solver:
            rows.append((f"    <ScalarVariable name=\"{name}\" valueReference=\"{vr}\" causality=\"parameter\" "
                         f"variability=\"tunable\" initial=\"exact\" description={quoteattr(d)}>\n"
                         f"      <Real unit=\"{unit}\" start=\"{_num(val)}\"{_minmax(SOLVER_TOL_MIN, SOLVER_TOL_MAX)}/>\n"
                         "    </ScalarVariable>\n", "solver"))
        index = {}
        for k, (_, kind) in enumerate(rows):
            index.setdefault(kind, []).append(k + 1)
        u_idx, p_idx, x_idx = index["input"][0], index["param"], index["start"]
        # Outputs: the knowns of a CS FMU in step mode are its inputs; "" = no direct feedthrough.
        unknowns = "".join(f"      <Unknown index=\"{k}\" dependencies=\"{u_idx if deps['u'][i] else ''}\"/>\n"
                           for i, k in enumerate(index["output"]))
        # InitialUnknowns: the knowns are the input and the parameters with initial="exact"
        # (the state start values and the plant parameters the outputs depend on).
        init = []
        for i, k in enumerate(index["output"]):
            d = ([u_idx] if deps["u"][i] else []) + [p_idx[j] for j in deps["p"][i]] + [x_idx[j] for j in deps["z"][i]]
            init.append(f"      <Unknown index=\"{k}\" dependencies=\"{' '.join(map(str, sorted(d)))}\"/>\n")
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
            + _unit_definitions([u for u in units if u != "s"] + ["s"])
            + '  <LogCategories>\n    <Category name="logStatusError"/>\n  </LogCategories>\n'
            + experiment +
            '  <ModelVariables>\n' + "".join(r for r, _ in rows) + '  </ModelVariables>\n'
            '  <ModelStructure>\n'
            f'    <Outputs>\n{"".join(unknowns)}    </Outputs>\n'
            f'    <InitialUnknowns>\n{"".join(init)}    </InitialUnknowns>\n'
            '  </ModelStructure>\n</fmiModelDescription>\n')
    # FMI 3.0
    rows = ['    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" '
            'unit="s" description="simulation time"/>\n',
            f'    <Float64 name="u_valve" valueReference="1" causality="input" variability="continuous" '
            f'description={quoteattr(u_desc)} unit="V" start="{_num(trim.u)}"/>\n']
    for i, (name, unit, d) in enumerate(outputs):
        rows.append(f'    <Float64 name={quoteattr(name)} valueReference="{100 + i}" causality="output" '
                    f'variability="continuous" initial="calculated" description={quoteattr(d)} unit={quoteattr(unit)}/>\n')
    for i, (name, unit, d, val, lo, hi, fixed) in enumerate(pars):
        rows.append(f'    <Float64 name={quoteattr(name)} valueReference="{1000 + i}" causality="parameter" '
                    f'variability="{"fixed" if fixed else "tunable"}" initial="exact" description={quoteattr(d)} '
                    f'unit={quoteattr(unit)} start="{_num(val)}"{_minmax(lo, hi)}/>\n')
    for i, (name, unit, d, val, lo, hi) in enumerate(starts):
        rows.append(f'    <Float64 name={quoteattr(name)} valueReference="{2000 + i}" causality="parameter" '
                    f'variability="fixed" initial="exact" description={quoteattr(d)} unit={quoteattr(unit)} '
                    f'start="{_num(val)}"{_minmax(lo, hi)}/>\n')
    for name, unit, d, val, vr in solver:
        rows.append(f'    <Float64 name="{name}" valueReference="{vr}" causality="parameter" variability="tunable" '
                    f'initial="exact" description={quoteattr(d)} unit="{unit}" start="{_num(val)}"'
                    f'{_minmax(SOLVER_TOL_MIN, SOLVER_TOL_MAX)}/>\n')
    outs = "".join(f'    <Output valueReference="{100 + i}" dependencies="{"1" if deps["u"][i] else ""}"/>\n'
                   for i in range(len(outputs)))
    inits = []
    for i in range(len(outputs)):
        d = ([1] if deps["u"][i] else []) + [1000 + j for j in deps["p"][i]] + [2000 + j for j in deps["z"][i]]
        inits.append(f'    <InitialUnknown valueReference="{100 + i}" dependencies="{" ".join(map(str, sorted(d)))}"/>\n')
    del nx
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
        + experiment +
        '  <ModelVariables>\n' + "".join(rows) + '  </ModelVariables>\n'
        f'  <ModelStructure>\n{outs}{"".join(inits)}  </ModelStructure>\n</fmiModelDescription>\n')


def _build_description(ident: str, sources: list[str]) -> str:
    files = "".join(f'      <SourceFile name="{f}"/>\n' for f in sources)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{ident}">\n'
            f'    <SourceFileSet language="C99">\n{files}    </SourceFileSet>\n'
            '  </BuildConfiguration>\n</fmiBuildDescription>\n')


def _build_cs(v: int, ident: str, guid: str, params: ParameterSet, tmp: Path,
              solver: str = DEFAULT_SOLVER) -> bytes:
    model, trim, outputs, pars, starts = _variables(params)
    root = tmp / "fmu"
    src = root / "sources"
    binp = root / "binaries" / PLATFORM_DIR[v]
    src.mkdir(parents=True)
    binp.mkdir(parents=True)
    sizes = _generate_model_code(model, src)
    (src / "plant_config.h").write_text(_config_header(model, trim, params, guid, sizes, pars, starts, solver))
    for name in _CS_SOURCES[v] + _CS_HEADERS:
        if not (src / name).exists():
            shutil.copy2(C_DIR / name, src / name)
    _gcc([src / f for f in _CS_SOURCES[v]], [src, fmi_headers_dir()], binp / f"{ident}.so")
    (root / "modelDescription.xml").write_text(
        _cs_model_description(v, ident, guid, model, trim, outputs, pars, starts, solver))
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

    md = ET.fromstring(xml.encode())
    token = md.get("instantiationToken")
    variables = list(md.find("ModelVariables"))
    vr_of = {e.get("name"): int(e.get("valueReference")) for e in variables}
    state_vrs = [vr_of[s.name] for s in model.states]
    start_vrs = [vr_of[f"{s.name}_start"] for s in model.states]
    bounds = {r[0]: (r[4], r[5]) for r in pars}
    bounds.update({r[0]: (r[4], r[5]) for r in starts})
    wrap = root / "sources" / f"{ident}_wrap.c"
    wrap.write_text(_patch_casadi_wrapper(wrap.read_text(), state_vrs, start_vrs,
                                          [float(s.scale) for s in model.states],
                                          guard=(token, variables, bounds)))
    gen = root / "sources" / f"{ident}.c"
    gen.write_text(_with_glibc_compat(gen.read_text()))
    shutil.copy2(C_DIR / GLIBC_COMPAT, root / "sources" / GLIBC_COMPAT)
    exact = {r[0]: r[3] for r in pars + starts}
    exact["u_valve"] = trim.u
    exact.update({s.name: trim.x_si[s.name] for s in model.states})
    der_units = {f"der({s.name})": _der_unit(s.unit) for s in model.states}
    units = _units([("u", "V")], outputs, pars, starts, [(n, un) for n, un in der_units.items()], [("t", "s")])
    md_path.write_text(_patch_casadi_xml(xml, units, dict(zip(state_vrs, start_vrs)), exact, der_units,
                                         _me_initial_dependencies(model, vr_of)))
    csrc = sorted((root / "sources").glob("*.c"))
    binp = root / "binaries" / PLATFORM_DIR[3]
    binp.mkdir(parents=True, exist_ok=True)
    _gcc(csrc, [root / "sources", fmi_headers_dir()], binp / f"{ident}.so")
    return _zip(root)


def _me_initial_dependencies(model, vr_of: dict) -> dict[int, list[int]]:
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
    kind, lo, hi, names = [_K_OTHER] * n, [-_BIG] * n, [_BIG] * n, ["?"] * n
    for e in variables:
        vr = int(e.get("valueReference"))
        if vr >= n:
            continue
        name, caus, var = e.get("name"), e.get("causality"), e.get("variability")
        names[vr] = name
        if caus == "parameter":
            kind[vr] = _K_FIXED if var == "fixed" else _K_TUNABLE
            b = bounds.get(name, (None, None))
            lo[vr] = -_BIG if b[0] is None else b[0]
            hi[vr] = _BIG if b[1] is None else b[1]
        elif caus == "input":
            kind[vr] = _K_INPUT
    arr = lambda v: ", ".join(_num(x) for x in v)  # noqa: E731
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


def _patch_casadi_wrapper(c: str, state_vrs, start_vrs, nominals=None, guard=None) -> str:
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


def _patch_casadi_xml(xml: str, units, state_start: dict, exact_starts: dict, der_units: dict,
                      initial_deps: dict) -> str:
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
    unit_xml = _unit_definitions(units, indent="    ")
    exp = (f'    <DefaultExperiment startTime="0" stopTime="2" tolerance="{_num(EXPERIMENT_TOLERANCE)}" '
           f'stepSize="{_num(1.0 / 9100.0)}"/>\n')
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
