"""Third-party plant FMUs in the master: interface choice, further inputs, divergence, log, summary."""
import json
import math
import warnings

import numpy as np
import pytest

from cosim.runner import run_to_dir, summary_line
from cosim.scenario import scenario_from_dict
from pythonfmu_build import RESOURCES, build_pythonfmu

J = 2.0


@pytest.fixture(scope="module")
def loaded_fmu(tmp_path_factory):
    return build_pythonfmu(RESOURCES / "loaded_plant.py", tmp_path_factory.mktemp("loaded"))


def _doc(fmu, **plant):
    return {
        "name": "loaded", "duration": 2.0,
        "plant": {"kind": "fmu", "fmu": str(fmu), "parameters": {"J": J},
                  "mapping": {"input": "u", "input_kind": "command", "dp": None, "p_a": None, "p_b": None},
                  **plant},
        "reference": {"nominal": 0.0},
        # a negligible controller: the motion is the load's alone
        "controller": {"kind": "lead", "lead": {"K": 1e-12, "z0": 0.9, "p0": 0.5}},
        "sensor": {"counts_per_rev": 4_000_000, "dac_bits": 24},
        "rates": {"fine_ratio": 10},
        "outputs": {"plots": False}}


def _beta(out):
    rows = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    return rows["t_s"], rows["beta_rad"]


def test_held_further_input(loaded_fmu, tmp_path):
    s = run_to_dir(scenario_from_dict(_doc(loaded_fmu, inputs={"load": 0.5})), tmp_path)
    assert s["status"] == "ok", s["message"]
    t, beta = _beta(tmp_path)
    np.testing.assert_allclose(beta, 0.5 * t**2 / (2 * J), rtol=1e-5, atol=1e-12)


def _zoh_response(load, T, N, n):
    """beta at the controller instants for the load sampled at every fine step start (exact)."""
    h = T / N
    beta = omega = 0.0
    out = [0.0]
    for j in range(n):
        for k in range(N):
            a = load(j * T + k * h) / J
            beta += omega * h + 0.5 * a * h * h
            omega += a * h
        out.append(beta)
    return np.array(out)


@pytest.mark.parametrize("interp", ["linear", "hold"])
def test_time_table_input_native_and_python_loop(loaded_fmu, tmp_path, monkeypatch, interp):
    (tmp_path / "load.csv").write_text("time,torque\n0,0\n1,1\n2,0.5\n")
    spec = {"load": {"table": str(tmp_path / "load.csv"), "column": "torque", "interpolation": interp}}
    s = run_to_dir(scenario_from_dict(_doc(loaded_fmu, inputs=spec)), tmp_path / "c")
    assert s["status"] == "ok", s["message"]
    t, beta = _beta(tmp_path / "c")
    if interp == "linear":
        load = lambda t: np.interp(t, [0, 1, 2], [0, 1, 0.5])  # noqa: E731
    else:
        load = lambda t: 0.0 if t < 1 else (1.0 if t < 2 else 0.5)  # noqa: E731
    ref = _zoh_response(load, 1 / 91, 10, len(t) - 1)
    # the D/A's LSB of the negligible controller output moves beta by < 1e-6 rad
    np.testing.assert_allclose(beta, ref, rtol=2e-3, atol=1e-6)
    # the compiled fine loop against its oracle, the Python loop: the same arithmetic
    from cosim import fine_loop
    from cosim.master import Master

    calls, run = [], fine_loop.NativeBlock.run_period
    monkeypatch.setattr(fine_loop.NativeBlock, "run_period", lambda self, *a, **k: calls.append(1) or run(self, *a, **k))
    recs = []
    for native in (True, False):
        m = Master(scenario_from_dict(_doc(loaded_fmu, inputs=spec)), native=native).setup()
        recs.append(m.run().recorder)
        assert bool(calls) == native   # the first run took the compiled loop, the second did not
        calls.clear()
    a, b = recs
    assert np.array_equal(a.data[: a.n], b.data[: b.n], equal_nan=True)


@pytest.mark.parametrize("inputs, match", [
    ({"torque": 1.0}, "no input 'torque'"),
    ({"u": 1.0}, "is the input the controller drives"),
])
def test_bad_further_inputs(loaded_fmu, tmp_path, inputs, match):
    with pytest.raises(ValueError, match=match):
        run_to_dir(scenario_from_dict(_doc(loaded_fmu, inputs=inputs)), tmp_path)


def test_missing_table_is_clear(loaded_fmu, tmp_path):
    with pytest.raises(ValueError, match="cannot be read"):
        run_to_dir(scenario_from_dict(_doc(loaded_fmu, inputs={"load": {"table": str(tmp_path / "x.csv")}})),
                   tmp_path)


def test_diverging_plant_is_a_fault_without_warnings(loaded_fmu, tmp_path):
    doc = _doc(loaded_fmu, output_limit=100.0)
    doc["duration"] = 30.0
    doc["controller"]["lead"] = {"K": -50.0, "z0": 0.9, "p0": 0.5}   # positive feedback
    doc["reference"] = {"nominal": 1.0}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = run_to_dir(scenario_from_dict(doc), tmp_path)
    assert s["status"] == "fault"
    assert "plant output 'beta' = -100." in s["message"] and "exceeds plant.output_limit = 100" in s["message"]
    assert s["fault_time_s"] == pytest.approx(math.sqrt(100 / (10 / (2 * J))), abs=0.05)  # saturated at 10 V
    assert len(summary_line(s)) < 300
    assert (tmp_path / "results.csv").exists()
    t, beta = _beta(tmp_path)
    assert np.all(np.isfinite(beta)) and len(t) > 10


def test_interface_is_honoured(all_fmus, tmp_path):
    cs2 = all_fmus["cs2"]
    base = {"name": "x", "duration": 0.1,
            "plant": {"kind": "fmu", "fmu": str(cs2)},
            "controller": {"kind": "lead", "lead": {"K": 1e-3, "z0": 0.9, "p0": 0.5}},
            "analog": {"kp": 1.5e-5, "dp_gain": 4e4},
            "outputs": {"plots": False}}
    for plant, match in (({"fmu_kind": "me"}, "no Model Exchange interface; it offers only Co-Simulation"),
                         ({"fmi_version": 3}, "is an FMI 2.0 FMU, not FMI 3")):
        doc = json.loads(json.dumps(base))
        doc["plant"].update(plant)
        with pytest.raises(ValueError, match=match):
            run_to_dir(scenario_from_dict(doc), tmp_path)


@pytest.mark.parametrize("version", [2, 3])
def test_summary_names_the_interface_that_ran(version, tmp_path):
    doc = {"name": "b", "duration": 0.2, "plant": {"kind": "builtin", "fmi_version": version, "fmu_kind": "cs"},
           "controller": {"kind": "lead"}, "outputs": {"plots": False}}
    s = run_to_dir(scenario_from_dict(doc), tmp_path)
    assert s["status"] == "ok"
    assert s["plant"]["fmi_version"] == f"{version}.0"
    assert s["plant"]["interface"] == "cs"
    assert s["plant"]["model_identifier"] == f"pneumo_plant_cs{version}"
    assert (tmp_path / "fmu.log").exists()


def test_builtin_controller_parameters_stay_with_the_master(tmp_path):
    """kp is a controller setting: the built-in FMU no longer has it, the analog loop uses it."""
    base = {"name": "kp", "duration": 1.0, "controller": {"kind": "lead"}, "outputs": {"plots": False},
            "reference": {"nominal": 600, "components": [{"kind": "step", "amplitude": 50, "time": 0.2}]}}
    runs = {}
    for kp in (1.5e-5, 3.0e-5):
        doc = json.loads(json.dumps(base))
        doc["plant"] = {"kind": "builtin", "parameters": {"kp": kp, "p_supply": 6.2e5}}
        s = run_to_dir(scenario_from_dict(doc), tmp_path / f"{kp:g}")
        assert s["status"] == "ok", s["message"]
        runs[kp] = np.genfromtxt(tmp_path / f"{kp:g}" / "results.csv", delimiter=",", names=True)["v_valve_V"]
    assert not np.array_equal(runs[1.5e-5], runs[3.0e-5])
