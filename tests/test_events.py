"""Timed events ([[events]]): checked before the run, applied at a controller instant, recorded."""
import json
import math

import numpy as np
import pytest

from cosim.master import Master
from cosim.runner import run_scenario, run_to_dir
from cosim.scenario import ScenarioError, load_scenario, scenario_from_dict
from pythonfmu_build import RESOURCES, build_pythonfmu


@pytest.fixture(scope="module")
def loaded_fmu(tmp_path_factory):
    return build_pythonfmu(RESOURCES / "loaded_plant.py", tmp_path_factory.mktemp("loaded_ev"))


def _loaded_doc(fmu, events, J=2.0):
    return {"name": "ev", "duration": 2.0,
            "plant": {"kind": "fmu", "fmu": str(fmu), "parameters": {"J": J}, "inputs": {"load": 0.5},
                      "mapping": {"input": "u", "input_kind": "command", "dp": None, "p_a": None, "p_b": None}},
            "reference": {"nominal": 0.0},
            "controller": {"kind": "lead", "lead": {"K": 1e-12, "z0": 0.9, "p0": 0.5}},
            "sensor": {"counts_per_rev": 4_000_000, "dac_bits": 24}, "rates": {"fine_ratio": 10},
            "outputs": {"plots": False}, "events": events}


def test_plant_parameter_event_changes_the_dynamics_at_the_instant(loaded_fmu, tmp_path):
    """J beta'' = load: J = 2 until the first controller instant at or after 0.7 s, then J = 0.5."""
    s = run_to_dir(scenario_from_dict(_loaded_doc(loaded_fmu, [{"time": 0.7, "set": {"plant.parameters.J": 0.5}}])),
                   tmp_path)
    assert s["status"] == "ok", s["message"]
    te = math.ceil(0.7 * 91 - 1e-9) / 91
    assert s["events"] == [{"time": 0.7, "applied_at_s": pytest.approx(te), "set": {"plant.parameters.J": 0.5}}]
    d = np.genfromtxt(tmp_path / "results.csv", delimiter=",", names=True)
    t, beta = d["t_s"], d["beta_rad"]
    be, we = 0.25 * te**2 / 2.0, 0.5 * te / 2.0
    ref = np.where(t <= te + 1e-12, 0.25 * t**2 / 2.0, be + we * (t - te) + 0.25 * (t - te) ** 2 / 0.5)
    np.testing.assert_allclose(beta, ref, rtol=1e-5, atol=1e-9)
    assert d["events"][t < te - 1e-9].max() == 0 and d["events"][-1] == 1


def test_reference_event_shifts_the_nominal(loaded_fmu, tmp_path):
    s = run_to_dir(scenario_from_dict(_loaded_doc(loaded_fmu, [{"time": 1.0, "set": {"reference.nominal": 250.0}}])),
                   tmp_path)
    d = np.genfromtxt(tmp_path / "results.csv", delimiter=",", names=True)
    assert np.all(d["ref_counts"][d["t_s"] < 1.0 - 1e-9] == 0.0)
    assert np.all(d["ref_counts"][d["t_s"] >= 1.0 - 1e-9] == 250.0)
    assert s["status"] == "ok"


@pytest.mark.parametrize("events, match", [
    ([{"time": 1.0, "set": {"plant.parameters.JJ": 1.0}}], "the FMU has no parameter 'JJ'"),
    ([{"time": 1.0, "set": {"controller.forgetting": 0.9}}], "controller.kind = 'adaptive'"),
])
def test_bad_events_on_a_third_party_plant(loaded_fmu, tmp_path, events, match):
    with pytest.raises(ValueError, match=match):
        run_to_dir(scenario_from_dict(_loaded_doc(loaded_fmu, events)), tmp_path)


def test_fixed_fmu_parameter_cannot_change(arm3_3, tmp_path):
    doc = {"name": "x", "duration": 1.0,
           "plant": {"kind": "fmu", "fmu": str(arm3_3),
                     "mapping": {"input": "u", "input_kind": "command", "dp": None, "p_a": None, "p_b": None}},
           "controller": {"kind": "lead", "lead": {"K": 1e-3, "z0": 0.9, "p0": 0.5}},
           "events": [{"time": 0.5, "set": {"plant.parameters.beta0": 1.0}}], "outputs": {"plots": False}}
    with pytest.raises(ValueError, match="'beta0' is fixed, not tunable"):
        Master(scenario_from_dict(doc)).setup()


@pytest.mark.parametrize("key, match", [("plant.parameters.beta_mid_counts", "fixed at initialisation"),
                                        ("plant.parameters.control_rate", "a controller setting"),
                                        ("plant.parameters.nope", "no parameter 'nope'")])
def test_bad_events_on_the_builtin_plant(key, match):
    doc = {"duration": 2.0, "events": [{"time": 1.0, "set": {key: 1.0}}]}
    with pytest.raises(ValueError, match=match):
        Master(scenario_from_dict(doc)).setup()


@pytest.mark.parametrize("doc, match", [
    ({"duration": 2.0, "events": [{"time": 3.0, "set": {"reference.nominal": 1.0}}]}, "after the end of the run"),
    ({"events": [{"time": 1.0, "set": {"controller.gain": 1.0}}]}, "an event can set plant.parameters.NAME"),
    ({"events": [{"time": 1.0, "set": {"controller.estimation": 0.5}}]}, "true or false"),
    ({"events": [{"time": 1.0, "set": {}}]}, "at least 1 item"),
])
def test_event_schema(doc, match):
    with pytest.raises(ScenarioError, match=match):
        scenario_from_dict(doc)


def test_controller_events_freeze_and_redesign(tmp_path):
    doc = {"name": "ctl", "duration": 9.0, "seed": 3,
           "reference": {"nominal": 600, "components": [{"kind": "sine", "amplitude": 70.0, "frequency": 1.0}]},
           "controller": {"kind": "adaptive", "switch_time": 3.0},
           "events": [{"time": 6.0, "set": {"controller.estimation": False, "controller.poles.wn": 8.0,
                                            "controller.forgetting": 0.99}}],
           "outputs": {"plots": False}}
    m = Master(scenario_from_dict(doc)).setup()
    a_star0 = m.controller.a_star.copy()
    res = m.run()
    assert res.status == "ok"
    assert m.controller.rls.forgetting == 0.99 and m.controller.config.wn == 8.0
    assert not np.allclose(m.controller.a_star, a_star0)
    t = res.recorder.column("t_s")
    th = res.recorder.column("theta_a1")
    after = t >= 6.0 - 1e-9
    assert np.all(th[after] == th[after][0])        # frozen
    assert np.ptp(th[(t > 4.0) & (t < 6.0 - 1e-9)]) > 0  # it was moving before


def test_payload_change_adaptive_recovers_lead_does_not(tmp_path):
    """The goal of the event scenarios: the adaptive loop's RMS error over the last 8 s within
    15 % of its error over the 8 s before the change."""
    s = run_scenario(load_scenario("payload-change"), tmp_path)
    assert s["status"] == "ok"
    assert s["event_recovery"]["ratio"] <= 1.15
    assert s["lead_variant"]["event_recovery"]["ratio"] > 1.3   # the fixed lead degrades
    assert (tmp_path / "recovery.png").exists() and (tmp_path / "lead" / "results.csv").exists()
    assert json.loads((tmp_path / "summary.json").read_text())["events"][0]["set"]["plant.parameters.J"] == 0.4


def test_supply_drop_adaptive_recovers(tmp_path):
    s = run_scenario(load_scenario("supply-drop"), tmp_path)
    assert s["status"] == "ok" and s["event_recovery"]["ratio"] <= 1.15


def test_paper_order3_robust_tracks_and_its_identification_is_consistent(tmp_path):
    """The paper's open problem on the built-in plant: order 3 with the recommended estimator
    (prediction-error fit of section 5's model with a damping term, forgetting 0.999) tracks over
    60 s better than the lead it replaces (measured RMS 25.8 against 29.5 counts) with no health
    flag (never at a bound, trace P 1.7e-3 at the end against its limit 2, frozen-time loop
    stable)."""
    s = run_to_dir(load_scenario("paper-order3-robust"), tmp_path, plots=False)
    assert s["status"] == "ok"
    assert s["verdict"] == "tracks", s.get("criteria")
    assert s["rms_error_after_counts"] < s["rms_error_before_counts"]
    assert s["identification"]["verdict"] == "consistent", s["identification"]
