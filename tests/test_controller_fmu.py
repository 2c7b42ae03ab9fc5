"""The controller FMU (issue 25): built from a scenario, driven with the built-in plant FMU by a loop
that uses FMPy only (tests/fmpy_coupling.py), it gives the encoder counts of ``pneumo run`` at
every controller sample, bit for bit."""
from __future__ import annotations

import subprocess
import zipfile

import numpy as np
import pytest

from cosim.controller_fmu import build_controller, controller_spec
from cosim.master import Master
from cosim.scenario import load_scenario
from fmu.build import build_fmu
from fmu.ccode import fmi_headers_dir

from fmpy_coupling import Slave, couple

LEAD = """
name = "lead-fmu"
duration = {duration}
[plant]
kind = "builtin"
fmi_version = {v}
[reference]
nominal = 560
[[reference.components]]
kind = "sine"
amplitude = 60.0
frequency = 1.0
[[reference.components]]
kind = "step"
amplitude = 15.0
time = 0.7
[controller]
kind = "lead"
[[events]]
time = 1.0
set = {{ "reference.nominal" = 600.0 }}
[[events]]
time = 1.5
set = {{ "plant.parameters.kp" = 1.5e-4, "plant.parameters.J" = 0.3 }}
"""


def _scenario(tmp_path, text: str):
    f = tmp_path / "sc.toml"
    f.write_text(text)
    return load_scenario(str(f))


def _master_and_fmpy(sc, v):
    """(master's columns, the FMPy loop's) for ``sc`` with FMI ``v`` FMUs on both sides."""
    res = Master(sc).setup().run()
    assert res.status == "ok", res.message
    rec = res.recorder
    m = Master(sc).setup()
    start = dict(m.start_values)
    m.close()
    from cosim.events import MASTER_PARAMETERS, EventSchedule

    sched = EventSchedule(sc)
    plant_events = []
    for j, ev in zip(sched.index, sched.events):
        vals = {k[len("plant.parameters."):]: v for k, v in ev.set.items()
                if k.startswith("plant.parameters.") and k[len("plant.parameters."):] not in MASTER_PARAMETERS}
        if vals:
            plant_events.append((j, vals))
    ctrl = build_controller(sc, v)
    out = couple(build_fmu(v, "cs"), ctrl, sc.duration, sc.rates.control_hz, sc.rates.fine_ratio, start,
                 plant_events)
    return rec, out


@pytest.mark.parametrize("v", [2, 3])
def test_lead_fmu_in_an_fmpy_loop_gives_the_counts_of_pneumo_run(tmp_path, v):
    sc = _scenario(tmp_path, LEAD.format(duration=2.0, v=v))
    rec, out = _master_and_fmpy(sc, v)
    counts = rec.column("beta_counts")
    assert len(out["counts"]) == len(counts) == 183
    np.testing.assert_array_equal(out["counts"], counts)
    np.testing.assert_array_equal(out["reference_counts"], rec.column("ref_counts"))
    np.testing.assert_array_equal(out["u_dac"], rec.column("u_dac_V"))
    assert np.ptp(counts) > 50  # the loop moved: a constant reading would prove nothing


@pytest.mark.parametrize("v", [2, 3])
def test_controller_fmu_description(tmp_path, v):
    sc = _scenario(tmp_path, LEAD.format(duration=2.0, v=v))
    path = build_controller(sc, v, out=tmp_path / "ctrl.fmu")
    from fmpy import read_model_description

    md = read_model_description(str(path), validate=True)
    assert float(md.defaultExperiment.stepSize) == 1.0 / 91.0 / 100.0
    if v == 3:
        assert float(md.coSimulation.fixedInternalStepSize) == 1.0 / 91.0 / 100.0
    byname = {x.name: x for x in md.modelVariables}
    assert byname["beta"].causality == "input" and byname["beta"].unit == "rad"
    assert byname["dp"].unit == "Pa" and byname["u_valve"].unit == "V"
    assert byname["kp"].variability == "tunable" and byname["kp"].unit == "V/Pa"
    assert byname["lead_p0"].variability == "fixed"
    deps = {o.variable.name: sorted(d.name for d in o.dependencies) for o in md.outputs}
    assert deps["u_valve"] == ["beta", "dp"]
    assert deps["counts"] == ["beta"]
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    assert not any(n.endswith(".py") for n in names)
    assert f"sources/fmi{v}_functions.c" in names and "sources/fmi_model.h" in names


def test_controller_fmu_sources_are_strict_c99(tmp_path):
    sc = _scenario(tmp_path, LEAD.format(duration=2.0, v=2))
    path = build_controller(sc, 2, out=tmp_path / "ctrl.fmu")
    with zipfile.ZipFile(path) as zf:
        zf.extractall(tmp_path / "x")
    for src in sorted((tmp_path / "x" / "sources").glob("*.c")):
        res = subprocess.run(["gcc", "-std=c99", "-pedantic-errors", "-Wall", "-Werror", "-c",
                              f"-I{tmp_path / 'x' / 'sources'}", f"-I{fmi_headers_dir()}", str(src), "-o",
                              str(tmp_path / "x.o")], capture_output=True, text=True)
        assert res.returncode == 0, f"{src.name}:\n{res.stderr[-2000:]}"


def test_controller_fmu_refuses_a_step_over_an_instant_and_fixed_sets(tmp_path):
    sc = _scenario(tmp_path, LEAD.format(duration=2.0, v=2))
    path = build_controller(sc, 2, out=tmp_path / "ctrl.fmu")
    s = Slave(path, "ctrl")
    try:
        h = s.default_step
        s.step(0.0, 50 * h)   # within the first period: allowed
        with pytest.raises(Exception):
            s.step(50 * h, 60 * h)   # passes over t_1
    finally:
        s.close()
    s = Slave(path, "ctrl")
    try:
        with pytest.raises(Exception):
            s.set({"lead_K": 1.0})   # fixed after initialisation
        s.set({"kp": 2e-4})          # tunable
        assert s.get("kp") == [2e-4]
    finally:
        s.close()


def test_scenarios_the_fmu_cannot_hold_are_refused_with_the_setting(tmp_path):
    sc = load_scenario("paper-mrac")
    with pytest.raises(ValueError, match="controller.kind"):
        controller_spec(sc)


def test_cli_builds_the_controller_fmu(tmp_path, capsys):
    from fmpy import read_model_description

    from pneumo_cli.cli import main

    f = tmp_path / "sc.toml"
    f.write_text(LEAD.format(duration=2.0, v=3))
    out = tmp_path / "ctrl.fmu"
    assert main(["build-fmu", "--controller", str(f), "--fmi", "3", "--out", str(out)]) == 0
    assert read_model_description(str(out), validate=True).fmiVersion == "3.0"
    assert main(["build-fmu", "--controller", str(f), "--kind", "me", "--out", str(tmp_path / "x.fmu")]) == 2
    assert "Co-Simulation" in capsys.readouterr().err


@pytest.mark.parametrize("name,v", [("paper-fig7", 2), ("paper-fig7", 3),
                                    pytest.param("paper-fig6", 2, marks=pytest.mark.slow),
                                    pytest.param("paper-fig6", 3, marks=pytest.mark.slow),
                                    pytest.param("payload-change", 2, marks=pytest.mark.slow),
                                    pytest.param("payload-change", 3, marks=pytest.mark.slow),
                                    pytest.param("paper-order3-robust", 2, marks=pytest.mark.slow),
                                    pytest.param("paper-order3-robust", 3, marks=pytest.mark.slow),
                                    *[pytest.param(n, 2, marks=pytest.mark.slow)
                                      for n in ("paper-fig3", "paper-fig4", "paper-fig5", "paper-order3", "supply-drop")]])
@pytest.mark.filterwarnings("ignore:reference component at 50 Hz")
def test_scenario_fmu_in_an_fmpy_loop_gives_the_counts_of_pneumo_run(name, v):
    """The issue's proof: the built-in scenarios, the whole run (the switch to pole placement at 5 s;
    payload-change's payload doubling at 20 s is set on the plant by the loop; paper-order3-robust's
    order-3 design from the compiled prediction-error estimator)."""
    sc = load_scenario(name)
    sc.plant.fmi_version = v
    rec, out = _master_and_fmpy(sc, v)
    counts = rec.column("beta_counts")
    assert len(out["counts"]) == len(counts) == int(round(sc.duration * 91)) + 1
    np.testing.assert_array_equal(out["counts"], counts)
    np.testing.assert_array_equal(out["u_dac"], rec.column("u_dac_V"))
    np.testing.assert_array_equal(out["reference_counts"], rec.column("ref_counts"))
    assert rec.column("adapting")[-1] == (sc.controller.kind == "adaptive")


@pytest.mark.parametrize("v", [2, 3])
def test_controller_fmu_exports_only_fmi_functions(tmp_path, v):
    """-fvisibility=hidden: the controller's core_* and pn_* stay inside, so a plant FMU and the
    controller FMU in one process (as in the loop above) cannot bind each other's internals."""
    import shutil

    if shutil.which("nm") is None:
        pytest.skip("nm (binutils) is not installed")
    sc = _scenario(tmp_path, LEAD.format(duration=2.0, v=v))
    path = build_controller(sc, v, out=tmp_path / "ctrl.fmu")
    with zipfile.ZipFile(path) as zf:
        (so,) = [n for n in zf.namelist() if n.startswith("binaries/") and not n.endswith("/")]
        zf.extract(so, tmp_path)
    out = subprocess.run(["nm", "-D", "--defined-only", str(tmp_path / so)], capture_output=True, text=True,
                         check=True).stdout
    names = [line.split()[-1] for line in out.splitlines() if line.strip()]
    assert names and all(n.startswith(f"fmi{v}") for n in names), names


ADAPTIVE_EVENTS = """
name = "adaptive-events"
duration = 9.0
[plant]
kind = "builtin"
fmi_version = {v}
[reference]
nominal = 600
[[reference.components]]
kind = "sine"
amplitude = 70.0
frequency = 1.0
[controller]
kind = "adaptive"
switch_time = 2.0
dead_zone = 0.2
cov_max = 1e5
[controller.poles]
wn = 12.566
zeta = 0.7
[[events]]
time = 3.0
set = {{ "controller.poles.wn" = 9.0, "controller.forgetting" = 0.99 }}
[[events]]
time = 4.5
set = {{ "controller.estimation" = false, "controller.poles.zeta" = 0.9 }}
[[events]]
time = 6.0
set = {{ "controller.estimation" = true, "reference.nominal" = 620.0, "plant.parameters.dp_command_gain" = 4.4e4 }}
"""


@pytest.mark.parametrize("v", [2, 3])
def test_controller_events_in_the_fmu_give_the_counts_of_pneumo_run(tmp_path, v):
    sc = _scenario(tmp_path, ADAPTIVE_EVENTS.format(v=v))
    rec, out = _master_and_fmpy(sc, v)
    np.testing.assert_array_equal(out["counts"], rec.column("beta_counts"))
    np.testing.assert_array_equal(out["u_dac"], rec.column("u_dac_V"))
    np.testing.assert_array_equal(out["reference_counts"], rec.column("ref_counts"))
    assert rec.column("events")[-1] == 3


@pytest.mark.parametrize("v", [2, 3])
def test_controller_fmu_state_can_be_saved_restored_and_serialised(tmp_path, v):
    """canGetAndSetFMUstate / canSerializeFMUstate are declared: a restored state repeats the run."""
    sc = _scenario(tmp_path, LEAD.format(duration=2.0, v=v))
    s = Slave(build_controller(sc, v, out=tmp_path / "ctrl.fmu"), "ctrl")
    f = s.fmu
    h = s.default_step
    q = 2 * np.pi / 4000

    def run(k0, n):
        out = []
        for k in range(k0, k0 + n):
            s.set({"beta": (560 + 40 * np.sin(k / 300)) * q, "dp": 1e4 * np.cos(k / 200)})
            out.append(s.get("u_valve", "counts", "u_dac"))
            s.step(k * h, h)
        return out

    try:
        run(0, 350)
        get, put = (f.getFMUState, f.setFMUState) if v == 3 else (f.getFMUstate, f.setFMUstate)
        ser, de = (f.serializeFMUState, f.deserializeFMUState) if v == 3 else (f.serializeFMUstate, f.deSerializeFMUstate)
        state = get()
        first = run(350, 420)
        put(state)
        assert run(350, 420) == first
        put(de(ser(state)))
        assert run(350, 420) == first
    finally:
        s.close()


SETTINGS = """
name = "fmu-settings"
duration = 2.5
noise_counts = 0.7
seed = 3
[plant]
kind = "builtin"
[reference]
nominal = 580
[[reference.components]]
kind = "square"
amplitude = 25.0
frequency = 0.8
start = 0.2
[[reference.components]]
kind = "ramp"
slope = 30.0
start = 0.5
stop = 1.5
[[reference.components]]
kind = "sine"
amplitude = 10.0
frequency = 2.0
phase = 0.4
start = 0.1
[controller]
kind = "lead"
u_limit = 6.0
[controller.lead]
crossover_hz = 2.5
[rates]
control_hz = 100.0
fine_ratio = 50
[sensor]
encoder_mode = "round"
dac_bits = 10
dac_range = 8.0
delay = 2
[analog]
v_sat = 7.0
"""


def test_the_fmu_follows_the_scenarios_settings(tmp_path):
    """Other rates, the rounding encoder, a coarser D/A, a computation delay, sensor noise, square,
    ramp and phased sine references: the FMU's arithmetic is the master's in each."""
    sc = _scenario(tmp_path, SETTINGS)
    rec, out = _master_and_fmpy(sc, 2)
    assert len(out["counts"]) == 251
    np.testing.assert_array_equal(out["counts"], rec.column("beta_counts"))
    np.testing.assert_array_equal(out["u_dac"], rec.column("u_dac_V"))
    np.testing.assert_array_equal(out["reference_counts"], rec.column("ref_counts"))
    assert np.unique(np.diff(rec.column("ref_counts"))).size > 3
