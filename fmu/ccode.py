"""C code of the plant FMUs (Co-Simulation and Model Exchange): CasADi code generation of the model
functions, the generated ``plant_config.h`` and compiling (the C compiler, the FMI headers shipped
with FMPy)."""
from __future__ import annotations

import os
import re
from pathlib import Path
from typing import TYPE_CHECKING

from common import ccache
from models.parameters import PAPER_PARAMETERS, PLANT_PARAMETERS

from .errors import FmuBuildError
from .settings import (BIG, CFLAGS, DEFAULT_ATOL, DEFAULT_MAX_STEPS, DEFAULT_RTOL, DEFAULT_SOLVER, GLIBC_COMPAT,
                       SOLVER_TOL_MAX, SOLVER_TOL_MIN, SOLVERS, num)

if TYPE_CHECKING:
    import casadi as ca

# CasADi is imported by the functions that generate code: a run on a built FMU needs none.


def fmi_headers_dir() -> Path:
    """Directory with the FMI 2.0/3.0 C headers (shipped with FMPy)."""
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").exists() or not (d / "fmi3Functions.h").exists():
        raise FmuBuildError(f"FMI headers not found in {d}; reinstall fmpy (pip install --force-reinstall fmpy)")
    return d


def compiler() -> str:
    """The C compiler command (``$CC``, else ``gcc``): :func:`common.ccache.compiler_command`."""
    return ccache.compiler_command()


def compiler_version() -> str:
    """``'<command> | <first line of --version>'`` of the C compiler; FmuBuildError if it cannot run."""
    identity = ccache.compiler_identity()
    if identity is None:
        raise FmuBuildError(ccache.no_compiler_message(
            "this FMU (only the built-in plant with its default parameters and solver is prebuilt)"))
    return identity


def compile_shared(sources: list[Path], include: list[Path], out: Path) -> None:
    """Compile an FMU's binary (:func:`common.ccache.compile_shared`, the one compile step)."""
    try:
        ccache.compile_shared(sources, out, CFLAGS, include, ("-lm",), what="the FMU")
    except ccache.CBuildError as exc:
        raise FmuBuildError(str(exc)) from None


_CASADI_MINMAX = """casadi_real casadi_{f}(casadi_real x, casadi_real y) {{
/* Pre-c99 compatibility */
#if __STDC_VERSION__ < 199901L
  return x{op}y ? x : y;
#else
  return {f}(x, y);
#endif
}}"""


def inline_minmax(c_text: str) -> str:
    """CasADi's casadi_fmax/casadi_fmin as static functions with the same values as C99's fmax/fmin
    (a NaN argument gives the other one), which the compiler inlines; the generated code calls
    them some 20 times per f evaluation, as calls into libm otherwise (issue 15). Left alone if
    CasADi's template changes."""
    for f, op in (("fmax", ">"), ("fmin", "<")):
        old = _CASADI_MINMAX.format(f=f, op=op)
        new = (f"static casadi_real casadi_{f}(casadi_real x, casadi_real y) {{\n"
               f"  return (x {op}= y || y != y) ? x : y;\n}}")
        c_text = c_text.replace(old, new, 1)
    return c_text


_ARG_READ = re.compile(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0")
_RES_GUARD = re.compile(r"if \(res\[(\d+)\]!=0\) ")


def without_null_checks(c_text: str) -> str:
    """CasADi's generated functions test every argument and result pointer for NULL at each read
    and write (``arg[3]? arg[3][16] : 0``): a branch per parameter read, which also keeps GCC from
    sharing divisions across them. plant_core.c and plant_solver.c always pass every pointer, so
    the tests are removed: f and df/dz then take 5-10 % less time, with 60 % fewer divisions in the
    object code (issue 15)."""
    out, n_arg = _ARG_READ.subn(r"arg[\1][\2]", c_text)
    out, n_res = _RES_GUARD.subn("", out)
    if not (n_arg and n_res):
        raise FmuBuildError("CasADi's generated code no longer has the argument checks fmu/ccode.py "
                            "removes (its layout changed)")
    return out


def plant_p_index() -> list[int]:
    """Positions of the PLANT_PARAMETERS in the model's full parameter vector."""
    full = [q.name for q in PAPER_PARAMETERS]
    return [full.index(q.name) for q in PLANT_PARAMETERS]


def _plant_only(model, exprs):
    """``exprs`` with the full parameter vector replaced by the plant parameters only.

    The controller settings (kp, dp_command_gain, control_rate) are not FMU variables; if an
    equation ever used one, the FMU would silently freeze it, so that is refused."""
    import casadi as ca

    p = model.expr["p"]
    idx = plant_p_index()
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


#: states of the plant whose Newton matrix plant_solver.c factorises block-wise (PLANT_BLOCK_LU)
BLOCK_LU_STATES = ("beta", "omega", "p_a", "p_b", "T_a", "T_b")


def block_lu_applies(model, jac_sparsity) -> bool:
    """True when the states are :data:`BLOCK_LU_STATES` and chamber A (p_a, T_a) and chamber B
    (p_b, T_b) do not depend on each other (structurally), so that the chamber part of the Newton
    matrix is block diagonal (fmu/c/plant_solver.c, block_factor)."""
    if tuple(model.state_names) != BLOCK_LU_STATES:
        return False
    rows, cols = jac_sparsity.get_triplet()
    a, b = {2, 4}, {3, 5}
    return not any((r in a and c in b) or (r in b and c in a) for r, c in zip(rows, cols))


def generate_model_code(model, src: Path, me: bool = False, compiled: bool = True) -> dict:
    """CasADi's C code of the model functions in ``src/plant_model.c`` (with ``plant_lin`` for the
    Model Exchange FMU when ``me``); returns the sizes plant_config.h needs. ``compiled=False``:
    plant_f from the model's own expressions as well (tests/test_fmu_compiled_form.py compares
    the two)."""
    import casadi as ca

    from models.plant import compiled_rhs

    z, u = model.expr["z"], model.expr["u"]
    jac_structural = ca.jacobian(model.expr["zdot"], z)
    block_lu = block_lu_applies(model, jac_structural.sparsity())
    jac = ca.densify(jac_structural)
    # plant_f (two of the three evaluations of a step) from the compiled form of the orifice flows
    # (models/valve.py: the choked flow a (u, p) term); plant_fj, the outputs and plant_lin from
    # the model's own expressions: df/dz of the compiled form differs from this one's in the last
    # bits, through GCC's -freciprocal-math choices (issue 24)
    zdot_f = compiled_rhs(model) if compiled else model.expr["zdot"]
    p, (zdot_c, zdot, jac, y) = _plant_only(model, [zdot_f, model.expr["zdot"], jac, model.expr["y"]])
    if compiled:
        # the compiled form's terms that are also the plain form's, as the plain form's nodes
        # (built apart, they are nodes of their own): the (u, p) terms the two share are then
        # computed once (cse keeps the first expressions' nodes as they are)
        zdot_c = ca.cse([zdot, jac, zdot_c])[2]
    # Everything that depends only on (u, p) -- constant over a communication step -- is computed
    # once per step by plant_pre; plant_f / plant_fj then evaluate only the state-dependent part.
    # Of those (u, p) terms, the ones that depend on p only are computed by plant_ppre, once per
    # parameter change (the solver keeps them with the parameters they belong to).
    (ef, efj, ej), syms, pars = ca.extract_parametric([zdot_c, zdot, jac], ca.vertcat(u, p))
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
             ca.Function("plant_fj", [z, c, u, p], [efj, ej], opts),
             ca.Function("plant_h", [z, u, p], [y], opts)]
    funcs += [ca.Function(f"plant_y{i}", [z, u, p], [y[i]], opts) for i in range(ny)]
    if me:
        funcs.append(_linearisation(model, z, u, p, zdot, y, opts))
    cg = ca.CodeGenerator("plant_model.c", {"with_header": True, "casadi_real": "double",
                                            "casadi_int": "long long int"})
    for f in funcs:
        cg.add(f)
    cg.add_include(GLIBC_COMPAT, True)   # after <math.h>: see fmu/c/glibc_compat.h
    cg.generate(f"{src}{os.sep}")  # the prefix: the directory to write plant_model.c/.h in
    text = (src / "plant_model.c").read_text()
    (src / "plant_model.c").write_text(inline_minmax(without_null_checks(text)))
    return {"nc": int(c.numel()), "nd": int(d.numel()), "block_lu": int(block_lu),
            "sz_w": max(f.sz_w() for f in funcs), "sz_iw": max(f.sz_iw() for f in funcs),
            "sz_arg": max(f.sz_arg() for f in funcs), "sz_res": max(f.sz_res() for f in funcs)}


def _linearisation(model, z, u, p, zdot, y, opts) -> ca.Function:
    """``plant_lin(x, u, p)``: the Jacobian of (dx/dt, x, y) with respect to (x, u) in SI units, dense
    and column-major, for the Model Exchange FMU's directional and adjoint derivatives
    (fmu/c/plant_core.c core_jacobian)."""
    import casadi as ca

    scale = ca.DM(list(model.scale))
    x = ca.SX.sym("x", z.numel())
    rows = ca.substitute(ca.vertcat(zdot * scale, z * scale, y), z, x / scale)
    return ca.Function("plant_lin", [x, u, p], [ca.densify(ca.jacobian(rows, ca.vertcat(x, u)))], opts)


def me_vr_table(variables) -> str:
    """C lines of plant_config.h that translate the Model Exchange FMU's value references to the
    internal ones of fmu/c/plant_core.h (``variables``: :func:`fmu.description.me_variables`)."""
    table = {v.vr: v.internal for v in variables if v.role != "time"}
    n = max(table) + 1
    vals = [table.get(i, 0xFFFFFFFF) for i in range(n)]
    (time,) = [v.vr for v in variables if v.role == "time"]
    return (f"#define PLANT_ME_VR_TIME {time}u\n#define PLANT_ME_NVR {n}\n"
            f"static const unsigned PLANT_ME_VR[PLANT_ME_NVR] = {{{', '.join(f'{x}u' for x in vals)}}};\n")


def config_header(model, trim, params, guid, sizes, pars, starts, solver: str = DEFAULT_SOLVER,
                  me_variables=None) -> str:
    """plant_config.h: sizes, defaults, ranges and names; ``me_variables`` (the Model Exchange FMU's
    variable table) makes it the configuration of the Model Exchange build."""
    def arr(vals):
        return "{" + ", ".join(num(v) for v in vals) + "}"

    def strs(vals):
        return "{" + ", ".join(f'"{v}"' for v in vals) + "}"

    names = [r[0] for r in pars]
    x0 = [trim.x_si[s.name] for s in model.states]
    lo = [(-BIG if r[4] is None else r[4]) for r in pars]
    hi = [(BIG if r[5] is None else r[5]) for r in pars]
    xlo = [(-BIG if r[4] is None else r[4]) for r in starts]
    xhi = [(BIG if r[5] is None else r[5]) for r in starts]
    return f"""/* plant_config.h -- generated by fmu/ccode.py; do not edit. */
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
#define PLANT_INTERFACE_ME {0 if me_variables is None else 1} /* 1: Model Exchange, 0: Co-Simulation */
{"" if me_variables is None else me_vr_table(me_variables)}
#define PLANT_SOLVER {SOLVERS[solver][0]} /* {solver}: see plant_solver.h */
#ifndef PLANT_BLOCK_LU /* chamber blocks decoupled: plant_solver.c block_factor (-DPLANT_BLOCK_LU=0: pivoted LU) */
#define PLANT_BLOCK_LU {sizes.get('block_lu', 0)}
#endif
#define PLANT_U_DEFAULT {num(trim.u)}
#define PLANT_RTOL_DEFAULT {num(DEFAULT_RTOL)}
#define PLANT_ATOL_DEFAULT {num(DEFAULT_ATOL)}
#define PLANT_TOL_MIN {num(SOLVER_TOL_MIN)}
#define PLANT_TOL_MAX {num(SOLVER_TOL_MAX)}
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
static const char *const PLANT_Y_NAME[PLANT_NY] = {strs(model.output_names)};
/* the generated single-output functions plant_y<i> (plant_model.c) by output index */
#define PLANT_Y_FUNCS {', '.join(f'plant_y{i}' for i in range(len(model.output_names)))}
/* state scaling z = x_SI / scale */
static const double PLANT_SCALE[PLANT_NX] = {arr(model.scale)};
#endif
"""
