"""The Modelica export, compiled and simulated by a third-party Modelica tool (rumoca, from PyPI),
against the CasADi plant.

rumoca (a Modelica compiler with its own DAE solver) loads the written ``.mo`` file as it is; a
small test harness model instantiates ``PneumaticArm`` and drives ``u_valve`` with a constant (rumoca
0.10 has no time-varying inputs from Python yet). Its trajectories are compared with
:func:`models.simulate.simulate` (CVODES on the CasADi plant) in every thermodynamic mode and spool
order, with valve steps in both directions that move the arm, to 1e-6 relative (max abs error over
max abs reference, per variable).
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rumoca

from pneumo_cli.cli import main
from models.modelica import modelica_text, write_modelica
from models.parameters import PAPER_PARAMETERS, PLANT_PARAMETERS, ParameterSet
from models.plant import OUTPUTS, build_plant
from models.simulate import simulate
from models.trim import find_trim

TOL = 1e-6
SPOOL_ONLY = {"spool_bandwidth": 1, "spool_damping": 2}


def _top_level_classes(text: str) -> list[str]:
    """Names of the classes that start at column 0 (the file's top-level classes)."""
    return re.findall(r"^(?:model|function|package|record|block|class|connector)\s+(\w+)", text, flags=re.M)


def test_one_self_contained_class_with_experiment_and_documentation():
    text = modelica_text(ParameterSet.paper())
    assert _top_level_classes(text) == ["PneumaticArm"]
    assert re.search(r"^  function orificeFlow\b", text, flags=re.M)
    assert re.search(r"annotation\(experiment\(StartTime=0, StopTime=2, Tolerance=1e-08, Interval=", text)
    assert "Documentation(info=" in text
    # pressures and temperatures cannot go below zero; parameters carry their ranges
    for name in ("p_a", "p_b", "T_a", "T_b"):
        assert re.search(rf"Real {name}\(unit=\"[^\"]+\", min=0,", text), name
    assert re.search(r'parameter Real kappa\(unit="1", min=1\.0000000000000002, max=1\.67\)', text)
    # no parameter the plant never uses: the controller settings, the spool at spool order 0
    for p in PAPER_PARAMETERS:
        declared = re.search(rf"parameter Real {p.name}\(", text) is not None
        assert declared == (p.role == "plant" and p.name not in SPOOL_ONLY), p.name


def test_rumoca_reads_structure_and_parameter_values():
    params = ParameterSet.paper()
    m = rumoca.Session().loads(modelica_text(params), model="PneumaticArm")
    plant = build_plant(params.options)
    assert m.structure().is_balanced
    assert list(m.states.names) == plant.state_names
    assert list(m.inputs.names) == ["u_valve"]
    assert {name for name, _, _ in OUTPUTS} <= set(m.outputs.names) | set(plant.state_names)
    values = {p.name: p for p in m.parameters}
    for p in PLANT_PARAMETERS:
        if p.name in SPOOL_ONLY:
            continue
        assert values[p.name].value == params[p.name], p.name
        assert values[p.name].unit == p.unit, p.name
    for info in plant.states:
        v = m.states[info.name]
        assert v.nominal == info.scale and v.fixed, info.name
    with pytest.raises(KeyError):
        values["kp"]


def test_equation_section_is_event_free():
    """Relations, min, max and if sit in functions (no events there); none in the equations."""
    text = modelica_text(ParameterSet.paper())
    eqs = text.split("\nequation\n", 1)[1].split("  annotation(", 1)[0]
    assert not re.search(r"\b(if|max|min|abs|noEvent)\b|[<>]=?|==", eqs), eqs


def _simulate_both(params: ParameterSet, du: float, t_end: float = 0.3, dt: float = 1e-3,
                   name: str = "PneumaticArm"):
    """rumoca's and the CasADi reference trajectories from the trim at beta_mid with u = trim + du."""
    plant = build_plant(params.options)
    trim = find_trim(params["beta_mid_counts"], params, model=plant)
    u = trim.u + du
    harness = f"\nmodel Check\n  {name} arm;\nequation\n  arm.u_valve = {u!r};\nend Check;\n"
    m = rumoca.Session().loads(modelica_text(params, model_name=name) + harness, model="Check")
    r = m.simulate((0.0, t_end), dt=dt, config=rumoca.SimConfig(rtol=1e-11, atol=1e-13))
    t = np.asarray(r.time)
    ref = simulate(t, np.full(len(t) - 1, u), trim.z, params, model=plant, rtol=1e-12, atol=1e-14)
    return r, ref


def _worst(r, ref, names):
    return {n: float(np.max(np.abs(np.asarray(r["arm." + n]) - ref.outputs[n])) / np.max(np.abs(ref.outputs[n])))
            for n in names}


@pytest.mark.parametrize("thermo", ["full", "adiabatic", "isothermal", "polytropic"])
@pytest.mark.parametrize("du", [0.3, -0.5])
def test_rumoca_simulation_matches_the_reference(thermo, du):
    params = ParameterSet.paper().with_overrides(thermo=thermo)
    r, ref = _simulate_both(params, du)
    assert np.ptp(ref.outputs["beta"]) > 1e-3  # the arm really moved
    err = _worst(r, ref, ["beta", "omega", "p_a", "p_b", "T_a", "x_piston", "force", "dp", "mdot_a", "spool"])
    assert max(err.values()) < TOL, err


@pytest.mark.parametrize("spool_order", [1, 2])
def test_rumoca_simulation_matches_with_spool_dynamics(spool_order):
    params = ParameterSet.paper().with_overrides(spool_order=spool_order)
    text = modelica_text(params)
    assert ("parameter Real spool_damping(" in text) == (spool_order == 2)
    r, ref = _simulate_both(params, 0.4)
    err = _worst(r, ref, ["beta", "omega", "p_a", "p_b", "dp", "spool"])
    assert max(err.values()) < TOL, err


def test_rumoca_simulation_matches_with_other_parameters_and_name():
    params = ParameterSet.paper().with_overrides({"p_supply": 7.0e5, "J": 0.3, "beta_mid_counts": 500})
    r, ref = _simulate_both(params, 0.3, name="Arm2")
    err = _worst(r, ref, ["beta", "p_a", "dp"])
    assert max(err.values()) < TOL, err


# ---------------------------------------------------------------- writer and CLI

def test_write_modelica_is_atomic_and_readable(tmp_path):
    path = write_modelica(ParameterSet.paper(), tmp_path / "sub" / "PneumaticArm.mo")
    text = path.read_text()
    assert text.count("model PneumaticArm") == 1 and text.rstrip().endswith("end PneumaticArm;")
    assert ('parameter Real p_supply(unit="Pa", min=100000.00000000001) = 600000.0 '
            '"absolute valve supply pressure (assumed') in text
    assert 'input Real u_valve(unit="V"' in text
    assert "max(pd/pu, Pcr)" in text
    assert list(tmp_path.glob("sub/.*.tmp")) == []


def test_model_name_is_used_and_checked(tmp_path):
    text = modelica_text(ParameterSet.paper(), model_name="Arm2")
    assert "model Arm2" in text and "orificeFlow(" in text and "Arm2_" not in text
    assert rumoca.Session().loads(text, model="Arm2").structure().is_balanced
    with pytest.raises(ValueError, match="model name"):
        modelica_text(ParameterSet.paper(), model_name="bad name")


def test_cli_writes_file(tmp_path, capsys):
    out = tmp_path / "PneumaticArm.mo"
    assert main(["export-modelica", "--thermo", "isothermal", "--out", str(out)]) == 0
    assert "thermo isothermal" in capsys.readouterr().out
    assert list(rumoca.Session().loads(out.read_text(), model="PneumaticArm").states.names) == \
        ["beta", "omega", "p_a", "p_b"]


def test_cli_params_file(tmp_path, capsys):
    toml = tmp_path / "p.toml"
    toml.write_text('[parameters]\np_supply = 7.0e5\n[options]\nthermo = "adiabatic"\nspool_order = 1\n')
    out = tmp_path / "A.mo"
    assert main(["export-modelica", "--params", str(toml), "--out", str(out)]) == 0
    capsys.readouterr()
    text = out.read_text()
    assert "parameter Real p_supply(unit=\"Pa\", min=100000.00000000001) = 700000.0" in text
    assert list(rumoca.Session().loads(text, model="PneumaticArm").states.names) == \
        ["beta", "omega", "p_a", "p_b", "T_a", "T_b", "spool"]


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
