"""Third-party plant FMUs (built with pythonfmu) in the co-simulation master."""
import json
import math

import numpy as np
import pytest

from controller import reduced_arma
from cosim.runner import run_to_dir
from cosim.scenario import scenario_from_dict
from pythonfmu_build import RESOURCES, build_pythonfmu

TAU, J, GAIN = 0.015, 0.15, 1.0
CPR = 4_000_000  # a fine encoder, so that identification sees the linear plant, not quantisation


@pytest.fixture(scope="module")
def linear_fmu(tmp_path_factory):
    return build_pythonfmu(RESOURCES / "linear_plant.py", tmp_path_factory.mktemp("lin"))


def _scenario(fmu, **kw):
    q = 2 * math.pi / CPR
    J_hat_counts = J * q / GAIN  # V s^2 / count: counts'' = u / J_hat behind the lag (section 5)
    doc = {
        "name": "third-party", "duration": 12.0, "seed": 1,
        "plant": {"kind": "fmu", "fmu": str(fmu), "parameters": {"tau": TAU, "J_hat": J, "gain": GAIN},
                  "mapping": {"input": "u", "input_kind": "command", "beta": "beta", "dp": None,
                              "p_a": None, "p_b": None}},
        "reference": {"nominal": 0.0, "components": [
            {"kind": "sine", "amplitude": 20000.0, "frequency": 0.5},
            # enough sines for persistent excitation of order 2n = 6 (each sine gives 2)
            {"kind": "sine", "amplitude": 3000.0, "frequency": 2.0},
            {"kind": "sine", "amplitude": 1000.0, "frequency": 7.0},
            {"kind": "sine", "amplitude": 500.0, "frequency": 13.0}]},
        "controller": {"kind": "adaptive", "order": 3, "forgetting": 0.995, "switch_time": 4.0,
                       "lead": {"J_hat": J_hat_counts, "tau": TAU, "crossover_hz": 2.0},
                       "poles": {"wn": 12.0, "zeta": 0.8}},
        "sensor": {"counts_per_rev": CPR, "dac_bits": 24},
        "rates": {"fine_ratio": 1},
        "outputs": {"plots": False},
    }
    doc.update(kw)
    return scenario_from_dict(doc), J_hat_counts


def test_adaptive_loop_identifies_and_tracks_a_third_party_plant(linear_fmu, tmp_path):
    sc, J_hat = _scenario(linear_fmu)
    summary = run_to_dir(sc, tmp_path)
    assert summary["status"] == "ok", summary["message"]
    a_true, b_true = reduced_arma(J_hat, TAU, sc.Ts)
    a, b = np.array(summary["final_theta"]["a"]), np.array(summary["final_theta"]["b"])
    # within a few 1e-3 of the exact ZOH model: the truncating encoder still biases RLS slightly
    print("theta a", a, a_true, "b", b, b_true)
    assert np.max(np.abs(a - a_true)) < 5e-3
    assert np.max(np.abs(b - b_true) / np.abs(b_true)) < 0.05
    # tracking: after adaptation the error is a fraction of the reference's excursion (the 7 and
    # 13 Hz excitation lies above the 2 Hz design bandwidth and is not followed)
    ref_rms = np.sqrt((20000.0**2 + 3000.0**2 + 1000.0**2 + 500.0**2) / 2)
    print("rms", summary["rms_error_before_counts"], summary["rms_error_after_counts"], ref_rms)
    assert summary["rms_error_after_counts"] < 0.25 * ref_rms
    assert summary["stable"]
    assert summary["controller_status"]["n_fallbacks"] == 0


def test_failing_fmu_keeps_partial_results(tmp_path_factory, tmp_path):
    fmu = build_pythonfmu(RESOURCES / "failing_plant.py", tmp_path_factory.mktemp("fail"))
    sc = scenario_from_dict({
        "name": "failing", "duration": 2.0,
        "plant": {"kind": "fmu", "fmu": str(fmu), "parameters": {"J": 1.0, "fail_time": 0.5},
                  "mapping": {"input": "u", "input_kind": "command", "dp": None, "p_a": None, "p_b": None}},
        "reference": {"nominal": 0.0},
        "controller": {"kind": "lead", "lead": {"K": 0.01, "z0": 0.9, "p0": 0.5}},
        "rates": {"fine_ratio": 2}})
    summary = run_to_dir(sc, tmp_path)
    assert summary["status"] == "fault"
    assert "fmi2DoStep" in summary["message"] or "doStep" in summary["message"]
    assert summary["fault_time_s"] == pytest.approx(0.5, abs=0.02)
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["status"] == "fault"
    rows = (tmp_path / "results.csv").read_text().splitlines()
    assert 40 < len(rows) < 50  # 0.5 s at 91 Hz, plus the header
