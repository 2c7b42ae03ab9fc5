"""Other people's FMUs without surprises (issue 20), with the C test FMUs of tests/c_fmus.py:

* ``osc`` (FMI 2, 3): no inputs; the outputs ``pos`` (initial="exact") and ``vel``
  (initial="approx") are the states, set before initialisation;
* ``ss`` (FMI 3): u, y, x sized by the structural parameters m, n, r (the Reference FMUs'
  StateSpace); ``x`` a local state with initial="exact"; doStep returns fmi3Fatal after t_fatal
  and the FMU aborts the process on any later call (which FMI forbids);
* ``static`` (FMI 2, 3): no states, y = k u + c, and a discrete input.

Runs that could hit the FMU's abort (a regression of the fatal-status handling) run in a
subprocess, so that the regression fails the test instead of killing the test session.
"""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pneumo_cli.cli import main
from fmu.errors import FmuUsageError
from fmu.loader import FmuPlant

ROOT = Path(__file__).resolve().parent.parent
W, ZETA = 2.0, 0.1  # the osc FMU's defaults


def _osc_exact(t, x0, v0, w=W, z=ZETA):
    """Damped oscillator pos'' + 2 z w pos' + w^2 pos = 0, pos(0) = x0, pos'(0) = v0."""
    wd = w * math.sqrt(1 - z * z)
    a = z * w
    return np.exp(-a * t) * (x0 * np.cos(wd * t) + (v0 + a * x0) / wd * np.sin(wd * t))


# ------------------------------------------------------------------------------- start values


@pytest.mark.parametrize("fixture", ["osc2", "osc3"])
@pytest.mark.parametrize("kind", ["cs", "me"])
def test_initial_exact_and_approx_states_are_set_before_initialisation(request, fixture, kind):
    """pos (initial="exact") and vel ("approx", which this FMU accepts only before
    EnterInitializationMode) start where asked; the trajectory is the exact one."""
    with FmuPlant.open(request.getfixturevalue(fixture), kind=kind) as p:
        p.setup(start_values={"pos": 2.0, "vel": 0.5})
        assert p.get(["pos", "vel"]) == [2.0, 0.5]
        io = p.bind([], ["pos"])
        ys = [io.step(0.01)[0] for _ in range(100)]
        np.testing.assert_allclose(ys, _osc_exact(0.01 * np.arange(1, 101), 2.0, 0.5), atol=1e-7)
        with pytest.raises(FmuUsageError, match="can only be set before setup"):
            p.set({"pos": 1.0})


def test_unsettable_variables_say_what_they_are(osc2, ss3):
    with FmuPlant.open(osc2) as p:
        with pytest.raises(FmuUsageError) as e:
            p.setup(start_values={"der(pos)": 1.0})
        msg = str(e.value)
        assert 'is a local (continuous, initial="calculated"' in msg and 'initial="exact" or "approx"' in msg
    with FmuPlant.open(ss3) as p:  # a local state with initial="exact" (StateSpace's x)
        p.setup(start_values={"x": [0.25, -1.0]})
        assert p.get("x") == [0.25, -1.0]


@pytest.mark.parametrize("kind", ["cs", "me"])
def test_fmu_simulate_set_initial_state(osc2, tmp_path, kind, capsys):
    out = tmp_path / "r.csv"
    assert main(["fmu", "simulate", str(osc2), "--kind", kind, "--set", "pos=2", "--set", "vel=0.5",
                 "--stop-time", "1", "--out", str(out)]) == 0
    df = pd.read_csv(out)
    assert (df.pos[0], df.vel[0]) == (2.0, 0.5)
    np.testing.assert_allclose(df.pos, _osc_exact(df.time.to_numpy(), 2.0, 0.5), atol=1e-6)
    assert main(["fmu", "simulate", str(osc2), "--set", "der(vel)=1", "--out", str(out), "--force"]) == 2
    assert 'initial="calculated"' in capsys.readouterr().err


def test_plant_start_sets_an_output_state_in_a_run(osc3, tmp_path):
    """[plant.start] takes initial="exact" outputs; linearize --plant starts from them."""
    toml = _plant_toml(tmp_path, osc3, 'input = ""\nbeta = "pos"', start="pos = 0.75\nvel = -0.5")
    doc = _linearize_json(toml)
    assert doc["operating_point"] == {"pos": 0.75, "vel": -0.5}


# ------------------------------------------------------------------------------- FMI 3 arrays

SS3 = ("n = 3\nm = 1\nr = 1\nA = [0, 1, 0, 0, 0, 1, -1, -2, -2]\nB = [0, 0, 1]\nC = [1, 0, 0]\nD = [0.5]\n"
       "x = [0.1, 0, 0]")
A3 = np.array([[0, 1, 0], [0, 0, 1], [-1, -2, -2]], dtype=float)


def _plant_toml(tmp_path, fmu, mapping, start="", name="plant.toml", extra=""):
    p = tmp_path / name
    p.write_text(f'[plant]\nkind = "fmu"\nfmu = "{fmu}"\n{extra}\n[plant.start]\n{start}\n[plant.mapping]\n'
                 f'input_kind = "command"\ndp = ""\np_a = ""\np_b = ""\n{mapping}\n')
    return p


def _linearize_json(toml, *extra):
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["linearize", "--plant", str(toml), "--json", *extra]) == 0
    return json.loads(buf.getvalue())


def test_linearize_resized_arrays_with_elements(ss3, tmp_path):
    """StateSpace at n = 3, m = r = 1: input u[1], beta y[1]; the sizes are those set, not the
    XML's defaults (2)."""
    toml = _plant_toml(tmp_path, ss3, 'input = "u[1]"\nbeta = "y[1]"', SS3)
    doc = _linearize_json(toml)
    assert doc["state_names"] == ["x[1]", "x[2]", "x[3]"]
    np.testing.assert_allclose(doc["A"], A3, atol=1e-8)
    np.testing.assert_allclose(doc["B"], [[0], [0], [1]], atol=1e-8)
    np.testing.assert_allclose(doc["C"], [[1, 0, 0]], atol=1e-8)
    np.testing.assert_allclose(doc["D"], [[0.5]], atol=1e-8)
    # D - C A^-1 B = 0.5 + 1 (char. polynomial s^3 + 2 s^2 + 2 s + 1)
    assert doc["dc_gain_beta"] == pytest.approx(1.5, rel=1e-8)
    assert doc["method"].startswith("central differences")
    tr = _linearize_json(toml, "--trim")  # one-element arrays as the trim's input and output
    assert tr["trim"]["input"]["u[1]"] == pytest.approx(0.1 / 1.5, rel=1e-8)  # y = 0.1 held: u = 0.1 / 1.5


def test_fmu_simulate_resized_arrays(ss3, tmp_path):
    out = tmp_path / "r.csv"
    assert main(["fmu", "simulate", str(ss3), "--set", "n=3", "--set", "m=1", "--set", "r=1",
                 "--set", "A=0,1,0,0,0,1,-1,-2,-2", "--set", "B=0,0,1", "--set", "C=1,0,0", "--set", "D=0",
                 "--set", "x=0.1,0,0", "--stop-time", "0.1", "--out", str(out)]) == 0
    df = pd.read_csv(out)
    assert list(df.columns) == ["time", "y[1]"]
    assert df["y[1]"][0] == 0.1
    assert main(["fmu", "simulate", str(ss3), "--set", "n=3", "--outputs", "x", "--set", "x=1,2,3",
                 "--set", "A=0,0,0,0,0,0,0,0,0", "--stop-time", "0.02", "--out", str(out), "--force"]) == 0
    assert list(pd.read_csv(out).columns) == ["time", "x[1]", "x[2]", "x[3]"]


def test_array_element_input_sets_only_its_element(ss3):
    """u[2] of a two-element input is driven; u[1] keeps its start value."""
    with FmuPlant.open(ss3, kind="cs") as p:
        p.setup(start_values={"D": [1, 0, 0, 1], "C": [0, 0, 0, 0], "u": [0.7, 0.0]})
        io = p.bind(["u[2]"], ["y[1]", "y[2]"])
        np.testing.assert_array_equal(io.step(0.01, [0.3]), [0.7, 0.3])
        with pytest.raises(FmuUsageError, match="shape 2; name one element, e.g. 'y\\[1\\]'"):
            p.bind(["u[1]"], ["y"])


@pytest.mark.parametrize("mapping, fragment", [
    ('input = "u"\nbeta = "y[1]"', "plant.mapping.input = 'u': 'u' is an array of shape 2; name one element"),
    ('input = "u[1]"\nbeta = "y"', "plant.mapping.beta = 'y': 'y' is an array of shape 2"),
    ('input = "u[1]"\nbeta = "t_fatal"', "plant.mapping.beta = 't_fatal': 't_fatal' is a parameter"),
    ('input = "u[3]"\nbeta = "y[1]"', "index 3 is outside 1..2"),
])
def test_mapping_checks(ss3, tmp_path, mapping, fragment, capsys):
    toml = _plant_toml(tmp_path, ss3, mapping)
    assert main(["linearize", "--plant", str(toml)]) == 2
    err = capsys.readouterr().err
    assert fragment in err and "Traceback" not in err


def test_run_refuses_beta_mapped_to_a_parameter(ss3, tmp_path, capsys):
    sc = _scenario(tmp_path, ss3, beta="t_fatal")
    assert main(["run", str(sc), "--out", str(tmp_path / "out")]) == 2
    assert "beta must be an output (or local) variable of Float type" in capsys.readouterr().err


@pytest.mark.parametrize("start, fragment", [
    ('"der(x)" = [1, 2]', "plant.start 'der(x)': 'der(x)' is a local (continuous, initial=\"calculated\""),
    ("xx = 1", "plant.start 'xx': FMU 'ss' has no settable variable 'xx'; did you mean x?"),
])
def test_plant_start_refusals_say_what_can_be_set(ss3, tmp_path, start, fragment, capsys):
    assert main(["run", str(_scenario(tmp_path, ss3, start=start)), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1


# ------------------------------------------------------------------------------- fatal status


def _scenario(tmp_path, fmu, beta="y[1]", start="t_fatal = 1.0", name="sc.toml"):
    p = tmp_path / name
    p.write_text(f'name = "fatal"\nduration = 2.0\n[plant]\nkind = "fmu"\nfmu = "{fmu}"\nfmu_kind = "cs"\n'
                 f'[plant.start]\n{start}\n[plant.mapping]\ninput = "u[1]"\ninput_kind = "command"\n'
                 f'beta = "{beta}"\ndp = ""\np_a = ""\np_b = ""\n[reference]\nnominal = 0.0\n'
                 '[controller]\nkind = "lead"\n[controller.lead]\nK = 0.01\nz0 = 0.9\np0 = 0.5\n'
                 '[rates]\nfine_ratio = 2\n[outputs]\nplots = true\n')
    return p


def _cli(*argv):
    return subprocess.run([sys.executable, "-m", "pneumo_cli.cli", *argv], capture_output=True, text=True, cwd=ROOT,
                          timeout=300)


def test_fatal_status_ends_the_run_as_a_fault_with_results(ss3, tmp_path):
    """doStep returns fmi3Fatal at t = 1 s: no FMI call afterwards (the FMU would abort the
    process), the run is a fault and everything is written into --out (plots included)."""
    out = tmp_path / "out"
    r = _cli("run", str(_scenario(tmp_path, ss3)), "--out", str(out))
    assert r.returncode == 1, r.stderr
    assert "after fmiFatal" not in r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "fault" and "status fatal" in s["message"]
    assert s["fault_time_s"] == pytest.approx(1.0, abs=0.02)
    rows = (out / "results.csv").read_text().splitlines()
    assert 90 < len(rows) < 95  # 1 s at 91 Hz, plus the header
    assert (out / "tracking.png").stat().st_size > 1000
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.partial")]
    assert "fmiFatal; no further FMI calls" in (out / "fmu.log").read_text()
    # y[1] stays 0 (x0 = 0, u = 0 at the zero reference): the summary warns
    assert any("plant output 'y[1]' (plant.mapping.beta) stayed at 0" in w for w in s["warnings"])


def test_error_status_frees_without_terminate(ss3, tmp_path):
    """After fmi3Error only freeInstance: this FMU logs an error if fmi3Terminate comes."""
    out = tmp_path / "out"
    r = _cli("run", str(_scenario(tmp_path, ss3, start="t_error = 0.5")), "--out", str(out))
    assert r.returncode == 1, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "fault" and "status error" in s["message"]
    assert s["fault_time_s"] == pytest.approx(0.5, abs=0.02)
    log = (out / "fmu.log").read_text()
    assert "t_error = 0.5 s" in log and "Terminate called after" not in log


def test_fatal_status_in_fmu_simulate_keeps_the_rows(ss3, tmp_path):
    out = tmp_path / "r.csv"
    r = _cli("fmu", "simulate", str(ss3), "--set", "t_fatal=0.5", "--step", "0.01", "--out", str(out))
    assert r.returncode == 1 and "status fatal" in r.stderr and "after fmiFatal" not in r.stderr
    assert len(pd.read_csv(out)) == 51  # t = 0 .. 0.5 s


def test_fatal_case_of_a_sweep_fails_alone(ss3, tmp_path):
    """Two sweep cases in one worker process (the plant cache): the fatal one is an error row or
    a fault, the next one runs on a fresh instance."""
    sc = _scenario(tmp_path, ss3)
    code = f"""
import json, sys
from cosim.scenario import load_scenario
from cosim.sweeps import run_case
doc = load_scenario({str(sc)!r}).model_dump(mode="json")
rows = [run_case(doc, {{"plant.start.t_fatal": t}}, f"c{{i}}", {str(tmp_path)!r}, False)
        for i, t in enumerate([1.0, 1e300, 0.5])]
print(json.dumps([[r.get("status"), r.get("message")] for r in rows]))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout.strip().splitlines()[-1])
    assert [s for s, _ in rows] == ["fault", "ok", "fault"], rows
    assert "status fatal" in rows[0][1]


# ------------------------------------------------------------------------------- linearisation


@pytest.mark.parametrize("fixture", ["static2", "static3"])
def test_static_plant_gives_D_and_its_dc_gain(request, fixture, tmp_path):
    toml = _plant_toml(tmp_path, request.getfixturevalue(fixture), 'input = "u"\nbeta = "y"', "k = 3.0")
    doc = _linearize_json(toml)
    assert doc["state_names"] == [] and doc["A"] == []
    assert doc["D"] == [[pytest.approx(3.0, rel=1e-9)]]
    assert doc["dc_gain_beta"] == pytest.approx(3.0, rel=1e-9)


def test_plant_without_inputs_gives_A_and_C(osc2, tmp_path, capsys):
    toml = _plant_toml(tmp_path, osc2, 'input = ""\nbeta = "pos"')
    doc = _linearize_json(toml)
    np.testing.assert_allclose(doc["A"], [[0, 1], [-W * W, -2 * ZETA * W]], atol=1e-8)
    np.testing.assert_allclose(doc["C"], [[1, 0]], atol=1e-9)
    assert doc["B"] == [[], []] and doc["u_op"] is None and doc["dc_gain_beta"] is None
    assert main(["linearize", "--plant", str(toml)]) == 0
    assert "no input" in capsys.readouterr().out
    # a run cannot drive a plant without inputs: a clear error, not a pydantic message
    sc = tmp_path / "sc.toml"
    sc.write_text(toml.read_text() + '[controller]\nkind = "lead"\n')
    assert main(["run", str(sc), "--out", str(tmp_path / "o")]) == 2
    assert "a closed loop needs an input" in capsys.readouterr().err


def test_study_vary_on_stateless_and_input_free_plants(static3, osc3, tmp_path, capsys):
    toml = _plant_toml(tmp_path, static3, 'input = "u"\nbeta = "y"')
    assert main(["study", "linearise", "--plant", str(toml), "--vary", "k", "1:3:1", "--out",
                 str(tmp_path / "s1")]) == 0
    df = pd.read_csv(tmp_path / "s1" / "study.csv")
    np.testing.assert_allclose(df.dc_gain_beta, [1, 2, 3], rtol=1e-9)
    toml2 = _plant_toml(tmp_path, osc3, 'input = ""\nbeta = "pos"', name="o.toml")
    # a start value (initial="exact" output) can be varied
    assert main(["study", "linearise", "--plant", str(toml2), "--vary", "pos", "1:2:1", "--out",
                 str(tmp_path / "s2")]) == 0
    assert "n/a" in capsys.readouterr().out


@pytest.mark.parametrize("fixture", ["osc2", "osc3"])
def test_directional_derivatives_are_checked_against_differences(request, fixture):
    """osc's directional derivatives are exact, or (dd_bug = 1) wrongly 0 for the outputs: the
    check reports the disagreement and the differences are used (C = [1, 0], not 0)."""
    from fmu.linearize import linearize_fmu

    fmu = request.getfixturevalue(fixture)
    with FmuPlant.open(fmu, kind="me") as p:
        p.setup()
        lin = linearize_fmu(p, [], ["pos"])
        assert lin.method == "dd" and lin.check["agree"] is True
        np.testing.assert_array_equal(lin.C, [[1.0, 0.0]])
    with FmuPlant.open(fmu, kind="me") as p:
        p.setup(start_values={"dd_bug": 1.0})
        lin = linearize_fmu(p, [], ["pos"])
        assert lin.method == "fd" and lin.check["agree"] is False
        assert lin.check["max_relative_difference"]["C"] == pytest.approx(1.0, rel=1e-6)
        assert "DISAGREE" in lin.method_text and "in C" in lin.method_text
        np.testing.assert_allclose(lin.C, [[1.0, 0.0]], atol=1e-8)
        np.testing.assert_allclose(lin.A, [[0, 1], [-W * W, -2 * ZETA * W]], atol=1e-8)
        # compared once: the next linearisation of the plant uses the differences straight away
        assert linearize_fmu(p, [], ["pos"]).method == "fd"
        # forced: the FMU's (wrong) numbers, said to be unchecked
        forced = linearize_fmu(p, [], ["pos"], method="dd")
        assert forced.method == "dd" and "unchecked" in forced.method_text
        np.testing.assert_array_equal(forced.C, [[0.0, 0.0]])


# ------------------------------------------------------------------------------- discrete inputs

TABLE = "time,u,ud\n0,0,0\n0.5,1,1\n0.8,1,3\n"


@pytest.mark.parametrize("fixture", ["static2", "static3"])
@pytest.mark.parametrize("kind", ["cs", "me"])
def test_discrete_input_is_held_between_rows(request, fixture, kind, tmp_path, capsys):
    """ud (discrete) is held between the rows, u (continuous) interpolated; on ME the change is
    set in event mode (this FMU refuses a discrete input in continuous-time mode, as FMI says).
    Row k: the outputs after the step from t_(k-1) with the inputs of t_(k-1)."""
    tab = tmp_path / "tab.csv"
    tab.write_text(TABLE)
    out = tmp_path / "r.csv"
    fmu = request.getfixturevalue(fixture)
    assert main(["fmu", "simulate", str(fmu), "--kind", kind, "--input", str(tab), "--step", "0.1",
                 "--out", str(out), "--plot", str(tmp_path / "r.png")]) == 0
    df = pd.read_csv(out)
    np.testing.assert_array_equal(df.yd, [0, 0, 0, 0, 0, 0, 1, 1, 1, 3, 3])
    np.testing.assert_allclose(df.y[1:6], 2.5 * np.array([0, 0.2, 0.4, 0.6, 0.8]) + 0.5, rtol=1e-12)
    assert (tmp_path / "r.png").stat().st_size > 1000
    assert "the table ends at t = 0.8 s" in capsys.readouterr().err  # a warning by default
    assert main(["fmu", "simulate", str(fmu), "--kind", kind, "--input", str(tab), "--step", "0.1",
                 "--out", str(out), "--force", "--short-table", "error"]) == 2
    assert "refused; extend the table, or give --short-table warn" in capsys.readouterr().err


def _discrete_run(tmp_path, fmu, kind, short="warn", interp=""):
    tab = tmp_path / "ud.csv"
    tab.write_text("time,ud\n0,0\n0.3,2\n0.6,-1\n")
    sc = tmp_path / f"sc_{kind}_{short}.toml"
    sc.write_text(f'name = "disc"\nduration = 1.0\n[plant]\nkind = "fmu"\nfmu = "{fmu}"\nfmu_kind = "{kind}"\n'
                  f'[plant.inputs.ud]\ntable = "{tab}"\nshort = "{short}"\n{interp}\n'
                  '[plant.mapping]\ninput = "u"\ninput_kind = "command"\nbeta = "yd"\ndp = ""\np_a = ""\np_b = ""\n'
                  '[reference]\nnominal = 0.0\n[controller]\nkind = "lead"\n[controller.lead]\nK = 0.0\n'
                  'z0 = 0.9\np0 = 0.5\n[sensor]\ncounts_per_rev = 4000000\n'
                  '[outputs]\nplots = false\n')
    return sc


@pytest.mark.parametrize("kind", ["cs", "me"])
def test_discrete_input_table_in_a_run(static3, tmp_path, kind, capsys):
    """[plant.inputs] time table of a discrete input: held (not interpolated) on CS and ME; the
    table ends at 0.6 s of a 1 s run: a warning in the summary, or refused with short = "error"."""
    out = tmp_path / f"o_{kind}"
    assert main(["run", str(_discrete_run(tmp_path, static3, kind)), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok"
    assert any("plant.inputs.ud: the table ends at t = 0.6 s" in w for w in s["warnings"])
    rec = pd.read_csv(out / "results.csv", comment="#")
    t, beta = rec["t_s"].to_numpy(), rec["beta_rad"].to_numpy()
    # beta = yd = ud of the last fine step's start (held): 0 before 0.3 s, 2 up to 0.6 s, then -1
    expect = np.where(t <= 0.3 + 1e-9, 0.0, np.where(t <= 0.6 + 1e-9, 2.0, -1.0))
    inner = (np.abs(t - 0.3) > 0.02) & (np.abs(t - 0.6) > 0.02)
    np.testing.assert_array_equal(beta[inner], expect[inner])
    capsys.readouterr()
    assert main(["run", str(_discrete_run(tmp_path, static3, kind, "error")), "--out", str(tmp_path / "e")]) == 2
    assert "the table ends at t = 0.6 s" in capsys.readouterr().err
    sc = _discrete_run(tmp_path, static3, kind, interp='interpolation = "linear"')
    assert main(["run", str(sc), "--out", str(tmp_path / "e2")]) == 2
    assert "discrete input" in capsys.readouterr().err


def test_vary_with_a_negative_start(osc3, tmp_path):
    toml = _plant_toml(tmp_path, osc3, 'input = ""\nbeta = "pos"')
    for i, vary in enumerate((["pos", "-1:0:0.5"], ["pos=-1:0:0.5"])):
        out = tmp_path / f"s{i}"
        assert main(["study", "linearise", "--plant", str(toml), "--vary", *vary, "--out", str(out)]) == 0
        assert list(pd.read_csv(out / "study.csv").pos) == [-1.0, -0.5, 0.0]


def test_info_suggests_array_elements_and_an_empty_input(ss3, osc2, capsys):
    assert main(["fmu", "info", str(ss3), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)["suggested_mapping"]
    assert (m["input"], m["beta"]) == ("u[1]", "y[1]")
    assert main(["fmu", "info", str(osc2), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["suggested_mapping"]["input"] is None and 'input = ""' in doc["suggested_toml"]


def test_closed_loop_on_resized_arrays_cs_and_me(ss3, tmp_path):
    """A run on StateSpace at n = 3, m = r = 1 (input u[1], beta y[1]) through both interfaces:
    CS (RK4, 20 substeps) and ME (the compiled integrator, rtol 1e-8) give the same arm angle."""
    from cosim.runner import run_to_dir
    from cosim.scenario import scenario_from_dict

    start = {"n": 3, "m": 1, "r": 1, "A": [0, 1, 0, 0, 0, 1, -1, -2, -2], "B": [0, 0, 1], "C": [1, 0, 0],
             "D": [0]}
    beta = {}
    for kind in ("cs", "me"):
        sc = scenario_from_dict({
            "name": f"ss3-{kind}", "duration": 3.0,
            "plant": {"kind": "fmu", "fmu": str(ss3), "fmu_kind": kind, "start": start,
                      "mapping": {"input": "u[1]", "input_kind": "command", "beta": "y[1]", "dp": None,
                                  "p_a": None, "p_b": None}},
            "reference": {"nominal": 100.0},
            "controller": {"kind": "lead", "lead": {"K": 0.001, "z0": 0.9, "p0": 0.5}},
            "outputs": {"plots": False}})
        s = run_to_dir(sc, tmp_path / kind)
        assert s["status"] == "ok" and not any("stayed at" in w for w in s["warnings"])
        beta[kind] = pd.read_csv(tmp_path / kind / "results.csv", comment="#")["beta_rad"].to_numpy()
    assert np.max(np.abs(beta["cs"])) > 0.01
    np.testing.assert_allclose(beta["me"], beta["cs"], atol=1e-8)


def test_reset_after_error_and_refused_after_fatal(ss3):
    """fmiReset after fmiError starts afresh (the run can be repeated); after fmiFatal FMI allows
    no call, so reset() is refused (no FMU call made: this FMU would abort)."""
    from fmu.errors import FmuCallError

    with FmuPlant.open(ss3, kind="cs") as p:
        p.setup(start_values={"t_error": 0.05})
        io = p.bind(["u[1]"], ["y[1]"])
        with pytest.raises(FmuCallError, match="status error"):
            for _ in range(10):
                io.step(0.01, [0.0])
        assert p.failed_status == 3
        p.reset(start_values={"t_error": 1e300})
        assert p.failed_status == 0
        io = p.bind(["u[1]"], ["y[1]"])
        for _ in range(10):
            io.step(0.01, [0.0])
        assert p.time == pytest.approx(0.1)
    code = f"""
from fmu.loader import FmuPlant
from fmu.errors import FmuCallError, FmuUsageError
p = FmuPlant.open({str(ss3)!r}, kind="cs")
p.setup(start_values={{"t_fatal": 0.05}})
io = p.bind(["u[1]"], ["y[1]"])
try:
    for _ in range(10):
        io.step(0.01, [0.0])
except FmuCallError:
    pass
try:
    p.reset()
except FmuUsageError as exc:
    print("refused:", exc)
p.close()
print("closed")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "refused: the FMU returned fmiFatal" in r.stdout and "closed" in r.stdout
