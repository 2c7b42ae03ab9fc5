"""The Modelica export, compiled by a third-party toolchain (pymoca), against the CasADi plant.

pymoca (``pymoca.parser.parse`` + ``pymoca.backends.casadi.generator.generate``) turns the written
``.mo`` file into a CasADi DAE: states, derivative symbols, algebraic variables, parameters with
their values, and one residual ``lhs - rhs`` per equation. :func:`explicit_rhs` solves that DAE by
substitution (every equation of the export is an explicit assignment), giving ``dx/dt`` and the
outputs as a function of ``(x, u, p)``; these are compared with ``PlantModel.rhs_si`` and
``PlantModel.h`` at trims and at perturbed states (moving arm, valve open both ways and saturated,
choked, subsonic, near-equal and reverse flows, end stops) in every thermodynamic mode.
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from cosim.cli import main
from models.modelica import modelica_text, write_modelica
from models.parameters import PAPER_PARAMETERS, ModelOptions, ParameterSet
from models.plant import OUTPUTS, build_plant
from models.arm import piston_offset
from models.trim import find_trim, stroke_range_counts

pymoca_parser = pytest.importorskip("pymoca.parser")
pymoca_generator = pytest.importorskip("pymoca.backends.casadi.generator")

REL = 1e-9
PARAM_NAMES = [p.name for p in PAPER_PARAMETERS]


@pytest.fixture(autouse=True)
def _casadi_div_alias(monkeypatch):
    """pymoca 0.12 maps Modelica ``/`` to ``MX.__div__``, an alias CasADi 3.8 dropped (Python 3 uses
    ``__truediv__``); restore it for the duration of a test. Toolchain compatibility only: the model
    text is untouched."""
    if not hasattr(ca.MX, "__div__"):
        monkeypatch.setattr(ca.MX, "__div__", ca.MX.__truediv__, raising=False)


def compile_with_pymoca(text: str, model_name: str = "PneumaticArm"):
    """Parse and flatten ``text`` with pymoca; return its CasADi ``Model``."""
    return pymoca_generator.generate(pymoca_parser.parse(text), model_name)


def explicit_rhs(model):
    """Solve pymoca's DAE by substitution.

    Returns ``(fun, state_names, output_names, free_parameter_names)`` where
    ``fun(x, u, p) -> (xdot, y)``; ``p`` holds the parameters whose value in the file is a number
    (the PAPER_PARAMETERS), derived ``final parameter``s are substituted by their expressions.
    """
    states = [v.symbol for v in model.states]
    ders = [v.symbol for v in model.der_states]
    algs = [v.symbol for v in model.alg_states]
    unknown = {s.name(): s for s in ders + algs}
    assigned = {}
    for eq in model.equations:
        # every equation of the export is "unknown = expression", i.e. residual unknown - expression
        # (CasADi folds "v - (-e)" into "v + e")
        sub, add = eq.is_op(ca.OP_SUB), eq.is_op(ca.OP_ADD)
        assert (sub or add) and eq.dep(0).is_symbolic(), f"not an explicit assignment: {eq}"
        name = eq.dep(0).name()
        assert name in unknown and name not in assigned, f"unexpected left-hand side {name}"
        assigned[name] = eq.dep(1) if sub else -eq.dep(1)
    assert set(assigned) == set(unknown), "DAE is not balanced"
    syms = [unknown[n] for n in assigned]
    exprs = list(assigned.values())
    for _ in range(len(exprs) + 1):
        if not ca.depends_on(ca.vertcat(*exprs), ca.vertcat(*syms)):
            break
        exprs = ca.substitute(exprs, syms, exprs)
    else:  # pragma: no cover
        raise AssertionError("algebraic loop in the exported equations")
    value = dict(zip(assigned, exprs))

    free, derived, derived_val = [], [], []
    for p in model.parameters:
        if isinstance(p.value, (int, float)):
            free.append(p.symbol)
        else:
            derived.append(p.symbol)
            derived_val.append(ca.MX(p.value))
    for _ in range(len(derived) + 1):
        if not derived or not ca.depends_on(ca.vertcat(*derived_val), ca.vertcat(*derived)):
            break
        derived_val = ca.substitute(derived_val, derived, derived_val)
    consts = [c.symbol for c in model.constants]
    const_val = [ca.MX(c.value) for c in model.constants]

    xdot = ca.vertcat(*[value[d.name()] for d in ders])
    out_names = list(model.outputs)
    y = ca.vertcat(*[value[n] if n in value else dict(zip([s.name() for s in states], states))[n]
                     for n in out_names])
    if derived:
        xdot, y = ca.substitute([xdot, y], derived, derived_val)
    if consts:
        xdot, y = ca.substitute([xdot, y], consts, const_val)
    u = ca.vertcat(*[v.symbol for v in model.inputs])
    fun = ca.Function("rhs_modelica", [ca.vertcat(*states), u, ca.vertcat(*free)], [xdot, y])
    return fun, [s.name() for s in states], out_names, [s.name() for s in free]


def compiled(params: ParameterSet, options: ModelOptions | None = None):
    return explicit_rhs(compile_with_pymoca(modelica_text(params, options)))


def test_pymoca_reads_structure_and_parameter_values():
    params = ParameterSet.paper()
    model = compile_with_pymoca(modelica_text(params))
    plant = build_plant(params.options)
    assert [s.symbol.name() for s in model.states] == plant.state_names
    assert [v.symbol.name() for v in model.inputs] == ["u_valve"]
    assert set(model.outputs) == {name for name, _, _ in OUTPUTS}
    by_name = {p.symbol.name(): p for p in model.parameters}
    for p in PAPER_PARAMETERS:
        assert by_name[p.name].value == params[p.name], p.name
        assert by_name[p.name].unit == p.unit, p.name
    # start values from the trim at beta_mid, nominal values equal to the CasADi scaling
    trim = find_trim(params["beta_mid_counts"], params, model=plant)
    for s, info in zip(model.states, plant.states):
        assert s.start == pytest.approx(trim.x_si[info.name], rel=1e-15, abs=1e-15)
        assert s.nominal == info.scale
        assert s.fixed
    assert model.inputs[0].start == pytest.approx(trim.u, rel=1e-15)


def test_equation_section_is_event_free():
    """Relations, min, max and if sit in functions (no events there); none in the equations."""
    text = modelica_text(ParameterSet.paper())
    eqs = text.split("\nequation\n", 1)[1]
    assert not re.search(r"\b(if|max|min|abs|noEvent)\b|[<>]=?|==", eqs), eqs


def _test_states(params, plant, trims):
    """(label, x_si, u) covering the regimes of the valve, chambers and arm."""
    thermal = "T_a" in plant.state_names
    cases = []
    for t in trims:
        cases.append((f"trim {t.beta_counts:g}", dict(t.x_si), t.u))
    base = dict(trims[1].x_si)
    ps, patm = params["p_supply"], params["p_atm"]

    def case(label, u, **x):
        s = dict(base)
        s.update(x)
        cases.append((label, s, u))

    case("moving, open S->A, choked into A", 5.0, omega=0.6, p_a=1.5e5, p_b=3.0e5)
    case("moving back, open S->B, choked into B", -6.0, omega=-0.9, p_a=4.0e5, p_b=1.3e5)
    case("subsonic S->A and A->E", 1.5, omega=0.2, p_a=5.5e5, p_b=1.2e5)
    case("near-equal pressures (laminar band)", 2.0, p_a=ps * 0.9995, p_b=patm * 1.0004)
    case("reverse flow A->S and E->B", 3.0, omega=-0.3, p_a=6.5e5, p_b=0.9e5)
    case("reverse flow E->A and B->S", -3.0, omega=0.3, p_a=0.85e5, p_b=6.6e5)
    case("saturated valve", 14.0, omega=1.5, p_a=2.2e5, p_b=5.0e5)
    case("saturated valve, negative", -25.0, omega=-2.0)
    case("valve at null", 0.0, omega=0.05)
    if thermal:
        case("hot A, cold B", 4.0, omega=0.4, T_a=340.0, T_b=270.0)
        case("hot A outflow, cold B inflow", -3.0, omega=-0.4, T_a=330.0, T_b=275.0)
    lo, hi = stroke_range_counts(params)
    rad = params.rad_per_count
    case("end stop at x = 0", 1.0, beta=(lo - 2.0) * rad, omega=-0.2)
    case("end stop at x = stroke", -1.0, beta=(hi + 2.0) * rad, omega=0.3)
    case("end stop, leaving", 1.0, beta=(hi + 1.0) * rad, omega=-0.3)
    if "spool" in plant.state_names:
        for label, s, u in list(cases):
            s2 = dict(s)
            s2["spool"] = 0.4 if u >= 0 else -0.7
            if "spool_rate" in s2:
                s2["spool_rate"] = 12.0
            cases.append((label + ", spool off command", s2, u))
    return cases


def _compare(params: ParameterSet, options: ModelOptions):
    fun, snames, onames, pnames = compiled(params, options)
    plant = build_plant(options)
    assert snames == plant.state_names
    extra = ["alpha_in", "alpha_out", "alpha"] if options.thermo == "polytropic" else []
    assert pnames == PARAM_NAMES + extra
    pv = params.vector()
    pv_mo = pv + [getattr(options, n) for n in extra]
    trims = [find_trim(b, params, model=plant) for b in (200, 600, 1000)]
    # floors: a rate of one state scale per second, one output scale (SI)
    floor = plant.scale
    out_floor = {"p_a": 1e5, "p_b": 1e5, "dp": 1e5, "T_a": 300.0, "T_b": 300.0, "force": 1.0,
                 "mdot_a": 1e-6, "mdot_b": 1e-6, "x_piston": 1e-3, "v_piston": 1e-3}
    worst = 0.0
    worst_big = 0.0
    report = []
    for label, x, u in _test_states(params, plant, trims):
        xs = np.array([x[n] for n in plant.state_names])
        want = plant.rhs_si(xs, u, params)
        xdot, y = fun(xs, u, pv_mo)
        got = np.asarray(xdot).ravel()
        err = np.abs(got - want) / np.maximum(np.abs(want), floor)
        worst = max(worst, float(err.max()))
        big = np.abs(want) > floor
        if big.any():
            worst_big = max(worst_big, float((np.abs(got - want)[big] / np.abs(want)[big]).max()))
        assert np.all(np.isfinite(got)), label
        assert err.max() < REL, (label, dict(zip(plant.state_names, zip(got, want))))
        yw = plant.outputs(plant.to_scaled(xs), u, params)
        yg = dict(zip(onames, np.asarray(y).ravel()))
        for name in onames:
            scale = out_floor.get(name, 1.0)
            assert abs(yg[name] - yw[name]) <= REL * max(abs(yw[name]), scale), (label, name)
        report.append((label, float(err.max())))
    return worst, worst_big, report


@pytest.mark.parametrize("thermo", ["full", "adiabatic", "isothermal", "polytropic"])
def test_rhs_matches_casadi_plant(thermo):
    params = ParameterSet.paper().with_overrides(thermo=thermo)
    worst, worst_big, report = _compare(params, params.options)
    print(f"\n{thermo}: max relative error {worst:.2e} (on rates above the floor {worst_big:.2e}), "
          f"{len(report)} states")
    assert worst < REL


@pytest.mark.parametrize("spool_order", [1, 2])
def test_rhs_matches_with_spool_dynamics(spool_order):
    params = ParameterSet.paper().with_overrides(spool_order=spool_order)
    worst, _, _ = _compare(params, params.options)
    assert worst < REL


@pytest.mark.parametrize("thermo", ["full", "polytropic"])
def test_rhs_matches_with_other_parameters_and_offset(thermo):
    """Distinct supply, exhaust and wall temperatures tell T_supply, T_atm and T_wall apart."""
    base = ParameterSet.paper()
    # a nonzero cyl_offset takes the other branch of pistonOffset; 2 mm keeps beta_mid in stroke
    c_default = float(piston_offset(dict(base.values)))
    params = base.with_overrides({"p_supply": 7.0e5, "h_wall": 35.0, "m_arm": 1.5, "Cf": 0.8,
                                  "cyl_offset": c_default + 0.002, "valve_leak_area": 1e-8,
                                  "T_supply": 290.0, "T_atm": 300.0, "T_wall": 305.0,
                                  "A_b": 7.0e-4, "x_dead_b": 0.0015},
                                 thermo=thermo, alpha_in=1.3, alpha_out=1.05, alpha=1.15)
    text = modelica_text(params)
    model = compile_with_pymoca(text)
    by_name = {p.symbol.name(): p for p in model.parameters}
    assert by_name["p_supply"].value == 7.0e5 and by_name["cyl_offset"].value == c_default + 0.002
    if thermo == "polytropic":
        assert by_name["alpha_out"].value == 1.05
    worst, _, _ = _compare(params, params.options)
    assert worst < REL


def test_short_trajectory_matches():
    """Integrate both right-hand sides from the trim with a valve step (same integrator settings)."""
    params = ParameterSet.paper()
    plant = build_plant(params.options)
    fun, _, _, _ = compiled(params, params.options)
    trim = find_trim(600, params, model=plant)
    x = ca.MX.sym("x", plant.nx)
    u = ca.MX.sym("u")
    pv = params.vector()
    scale = plant.scale
    ode_ref = plant.f(x, u, pv)
    ode_mo = fun(x * scale, u, pv)[0] / scale
    opts = {"abstol": 1e-12, "reltol": 1e-12}
    t = np.linspace(0.0, 0.05, 11)
    results = []
    for ode in (ode_ref, ode_mo):
        F = ca.integrator("F", "cvodes", {"x": x, "p": u, "ode": ode}, 0.0, t[1:], opts)
        results.append(np.asarray(F(x0=trim.z, p=trim.u + 1.5)["xf"]))
    ref, got = results
    assert np.ptp(ref[0]) > 1e-3  # the arm really moved
    assert np.max(np.abs(got - ref)) < 1e-7


# ---------------------------------------------------------------- writer and CLI

def test_write_modelica_is_atomic_and_readable(tmp_path):
    path = write_modelica(ParameterSet.paper(), tmp_path / "sub" / "PneumaticArm.mo")
    text = path.read_text()
    assert text.count("model PneumaticArm") == 1 and text.rstrip().endswith("end PneumaticArm;")
    assert 'parameter Real p_supply(unit="Pa") = 600000.0 "absolute valve supply pressure (assumed' in text
    assert 'input Real u_valve(unit="V"' in text
    assert "max(pd/pu, Pcr)" in text
    assert list(tmp_path.glob("sub/.*.tmp")) == []


def test_model_name_is_used_and_checked(tmp_path):
    text = modelica_text(ParameterSet.paper(), model_name="Arm2")
    assert "model Arm2" in text and "Arm2_orificeFlow(" in text
    compile_with_pymoca(text, "Arm2")
    with pytest.raises(ValueError, match="model name"):
        modelica_text(ParameterSet.paper(), model_name="bad name")


def test_cli_writes_file(tmp_path, capsys):
    out = tmp_path / "PneumaticArm.mo"
    assert main(["export-modelica", "--thermo", "isothermal", "--out", str(out)]) == 0
    assert "thermo isothermal" in capsys.readouterr().out
    model = compile_with_pymoca(out.read_text())
    assert [s.symbol.name() for s in model.states] == ["beta", "omega", "p_a", "p_b"]


def test_cli_params_file(tmp_path, capsys):
    toml = tmp_path / "p.toml"
    toml.write_text('[parameters]\np_supply = 7.0e5\n[options]\nthermo = "adiabatic"\nspool_order = 1\n')
    out = tmp_path / "A.mo"
    assert main(["export-modelica", "--params", str(toml), "--out", str(out)]) == 0
    capsys.readouterr()
    text = out.read_text()
    assert "parameter Real p_supply(unit=\"Pa\") = 700000.0" in text
    model = compile_with_pymoca(text)
    assert [s.symbol.name() for s in model.states] == ["beta", "omega", "p_a", "p_b", "T_a", "T_b", "spool"]


@pytest.mark.parametrize("content, fragment", [
    (None, "does not exist"),
    ("[parameters]\nA_a = -1.0\n", "'A_a'"),
    ("[parameters]\nnot toml", "not valid TOML"),
    ("[parameters]\np_suply = 6e5\n", "did you mean p_supply"),
])
def test_cli_bad_params_exit_code_2(tmp_path, capsys, content, fragment):
    bad = tmp_path / "bad.toml"
    if content is not None:
        bad.write_text(content)
    out = tmp_path / "x.mo"
    assert main(["export-modelica", "--params", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err
    assert not out.exists()


def test_cli_bad_params_from_the_shell(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[parameters]\nkappa = 0.5\n")
    exe = Path(sys.executable).with_name("pneumo")
    if not exe.exists():
        pytest.skip("pneumo entry point not installed")
    proc = subprocess.run([str(exe), "export-modelica", "--params", str(bad), "--out",
                           str(tmp_path / "x.mo")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "'kappa'" in proc.stderr and "Traceback" not in proc.stderr


def test_cli_unwritable_out_exit_code_2(tmp_path, capsys):
    assert main(["export-modelica", "--out", str(tmp_path)]) == 2  # a directory
    assert "Traceback" not in capsys.readouterr().err
