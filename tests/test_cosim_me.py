"""Model Exchange plants in the master (compiled integrator with events), FMI 3 arrays and types.

The C test FMUs of tests/c_fmus.py: ``arm3`` (third-order linear plant, FMI 2 and 3), ``ball``
(state and time events), ``linear`` (FMI 3 arrays sized by the structural parameter ``n``).
"""
import math
import warnings

import numpy as np
import pytest

from controller import reduced_arma
from cosim.runner import run_to_dir
from cosim.scenario import scenario_from_dict
from fmu.loader import FmuPlant


TAU, J, GAIN = 0.015, 0.15, 1.0
CPR = 4_000_000
H = 1 / 9100


def _doc(fmu, mapping=None, **plant):
    q = 2 * math.pi / CPR
    return {
        "name": "me-plant", "duration": 12.0, "seed": 1,
        "plant": {"kind": "fmu", "fmu": str(fmu),
                  "mapping": {"input": "u", "input_kind": "command", "beta": "beta", "dp": None,
                              "p_a": None, "p_b": None, **(mapping or {})}, **plant},
        "reference": {"nominal": 0.0, "components": [
            {"kind": "sine", "amplitude": 20000.0, "frequency": 0.5},
            {"kind": "sine", "amplitude": 3000.0, "frequency": 2.0},
            {"kind": "sine", "amplitude": 1000.0, "frequency": 7.0},
            {"kind": "sine", "amplitude": 500.0, "frequency": 13.0}]},
        "controller": {"kind": "adaptive", "order": 3, "forgetting": 0.995, "switch_time": 4.0,
                       "lead": {"J_hat": J * q / GAIN, "tau": TAU, "crossover_hz": 2.0},
                       "poles": {"wn": 12.0, "zeta": 0.8}},
        "sensor": {"counts_per_rev": CPR, "dac_bits": 24},
        "rates": {"fine_ratio": 1},
        "outputs": {"plots": False},
    }


def _column(out, name):
    rows = np.genfromtxt(out / "results.csv", delimiter=",", names=True)
    return rows[name]


@pytest.mark.parametrize("fixture", ["arm3_2_me", "arm3_3_me"])
def test_me_only_plants_identified_in_closed_loop(fixture, request, tmp_path):
    fmu = request.getfixturevalue(fixture)
    sc = scenario_from_dict(_doc(fmu))
    s = run_to_dir(sc, tmp_path)
    assert s["status"] == "ok", s["message"]
    assert s["plant"]["interface"] == "me" and s["plant"]["model_identifier"] == "arm3"
    assert s["plant"]["me_stats"]["steps"] > 0
    a_true, b_true = reduced_arma(J * (2 * math.pi / CPR) / GAIN, TAU, sc.Ts)
    a, b = np.array(s["final_theta"]["a"]), np.array(s["final_theta"]["b"])
    assert np.max(np.abs(a - a_true)) < 5e-3
    assert np.max(np.abs(b - b_true) / np.abs(b_true)) < 0.05


def test_me_path_matches_cs_path(arm3_3, tmp_path):
    doc = _doc(arm3_3)
    doc["duration"] = 6.0
    runs = {}
    for kind in ("cs", "me"):
        doc["plant"]["fmu_kind"] = kind
        s = run_to_dir(scenario_from_dict(doc), tmp_path / kind)
        assert s["status"] == "ok" and s["plant"]["interface"] == kind
        runs[kind] = _column(tmp_path / kind, "beta_rad")
    # the CS interface is exact; the ME integrator works to rtol 1e-8 on nominal-scaled states
    scale = np.max(np.abs(runs["cs"]))
    assert np.max(np.abs(runs["me"] - runs["cs"])) < 1e-6 * scale


def test_builtin_me_fmu_tracks_the_cs_fmu_within_a_count(tmp_path):
    base = {"name": "fig7-short", "duration": 6.0, "seed": 7,
            "reference": {"nominal": 600, "components": [{"kind": "sine", "amplitude": 70.0, "frequency": 1.0}]},
            "controller": {"kind": "adaptive", "order": 2, "switch_time": 5.0, "poles": {"wn": 12.566, "zeta": 0.7}},
            "outputs": {"plots": False}}
    counts = {}
    for kind in ("cs", "me"):
        doc = {**base, "plant": {"kind": "builtin", "fmi_version": 3, "fmu_kind": kind}}
        s = run_to_dir(scenario_from_dict(doc), tmp_path / kind)
        assert s["status"] == "ok", s["message"]
        assert s["plant"]["model_identifier"] == f"pneumo_plant_{kind}3"
        counts[kind] = _column(tmp_path / kind, "beta_counts")
    assert np.max(np.abs(counts["me"] - counts["cs"])) <= 1


@pytest.mark.parametrize("fixture", ["ball2", "ball3"])
def test_events_through_the_loader(fixture, request):
    """Impacts located (never below the floor), the kick at t_kick, ME against the exact CS."""
    fmu = request.getfixturevalue(fixture)
    n = int(round(2.0 / H))
    out = {}
    for kind in ("me", "cs"):
        with FmuPlant.open(fmu, kind=kind) as p:
            p.setup()
            io = p.bind(["a_in"], ["h", "v", "bounces"])
            out[kind] = np.array([io.step(H, 0.0).copy() for _ in range(n)])
    me, cs = out["me"], out["cs"]
    assert me[:, 0].min() > -1e-9
    k = int(np.argmax(me[:, 2] > 0))           # first step that ends after the first impact
    t_hit = math.sqrt(2 / 9.81)
    assert k * H < t_hit <= (k + 1) * H
    assert np.array_equal(me[:, 2], cs[:, 2])
    np.testing.assert_allclose(me[:, :2], cs[:, :2], atol=1e-7)
    dv = np.where(np.diff(me[:, 2]) == 0, np.diff(me[:, 1]), 0.0)   # impacts left out
    kick = int(np.argmax(dv))                  # the step ending at t = (kick + 2) H holds the kick
    assert abs((kick + 2) * H - 1.5) <= H * 1.01
    assert dv[kick] == pytest.approx(3.0 - 9.81 * H, abs=1e-9)


def _linear_doc(fmu, start, beta="x[1]", **kw):
    doc = _doc(fmu, mapping={"beta": beta})
    doc["plant"]["start"] = start
    doc["plant"].update(kw)
    doc["duration"] = 6.0
    return doc


ARM3_AS_LINEAR = {"n": 3, "A": [0, 1, 0, 0, 0, 1 / J, 0, 0, -1 / TAU], "B": [0, 0, GAIN / TAU],
                  "C": [1, 0, 0], "x0": [0, 0, 0]}


def test_array_start_values_and_element_mapping(linear3_me, arm3_3_me, tmp_path):
    """The arm3 plant written as linear x' = A x + B u with n = 3 set as a structural parameter
    and the array parameters as flat row-major lists; beta mapped to the element x[1]."""
    s = run_to_dir(scenario_from_dict(_linear_doc(linear3_me, ARM3_AS_LINEAR)), tmp_path / "lin")
    assert s["status"] == "ok", s["message"]
    doc = _doc(arm3_3_me)
    doc["duration"] = 6.0
    run_to_dir(scenario_from_dict(doc), tmp_path / "arm")
    a, b = _column(tmp_path / "lin", "beta_rad"), _column(tmp_path / "arm", "beta_rad")
    assert np.max(np.abs(a - b)) < 1e-6 * np.max(np.abs(b))
    # the same through a Float32 output (y32 = C x): read as float32, within its precision
    s = run_to_dir(scenario_from_dict(_linear_doc(linear3_me, ARM3_AS_LINEAR, beta="y32")), tmp_path / "f32")
    assert s["status"] == "ok", s["message"]
    c = _column(tmp_path / "f32", "beta_rad")
    assert np.max(np.abs(c - a)) < 1e-6 * np.max(np.abs(a)) + 1e-5


@pytest.mark.parametrize("start, match", [
    ({"A": [1.0, 2.0, 3.0]}, r"variable 'A' has 4 element\(s\) \(shape 2x2, row-major"),
    ({"n": 3, "A": [0.0] * 4}, r"variable 'A' has 9 element\(s\) \(shape 3x3"),
    ({"n": 2.5}, "structural parameter 'n' takes an integer"),
    ({"mode": 1}, r"'mode' is an integer variable \(Int32\)"),
    ({"flag": 1}, r"'flag' is a Boolean variable"),
])
def test_bad_array_and_type_values(linear3_me, tmp_path, start, match):
    with pytest.raises(ValueError, match=match):
        run_to_dir(scenario_from_dict(_linear_doc(linear3_me, start)), tmp_path)


@pytest.mark.parametrize("beta, match", [("x[4]", r"index 4 is outside 1..3"), ("x[1,1]", "has 1 dimension"),
                                         ("y[1]", "is a scalar")])
def test_bad_element_names(linear3_me, tmp_path, beta, match):
    with pytest.raises(ValueError, match=match):
        run_to_dir(scenario_from_dict(_linear_doc(linear3_me, ARM3_AS_LINEAR, beta=beta)), tmp_path)


def test_diverging_plant_ends_at_the_output_limit_without_warnings(linear3_me, tmp_path):
    """x' = 5 x from x0 = 1: 1e9 at t = ln(1e9)/5 = 4.14 s; the default limit ends the run."""
    start = {"n": 1, "A": [5.0], "B": [0.0], "C": [1.0], "x0": [1.0]}
    doc = _linear_doc(linear3_me, start, beta="y")
    doc["duration"] = 10.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = run_to_dir(scenario_from_dict(doc), tmp_path)
    assert s["status"] == "fault"
    assert "exceeds plant.output_limit = 1e+09" in s["message"]
    assert s["fault_time_s"] == pytest.approx(math.log(1e9) / 5, abs=0.02)
    assert np.all(np.isfinite(_column(tmp_path, "beta_rad")))


def test_fmu_log_reaches_the_message_and_fmu_log(arm3_3_me, tmp_path):
    doc = _doc(arm3_3_me)
    doc["plant"]["parameters"] = {"tau": 0.0}
    with pytest.raises(ValueError, match=r"FMU log: .*tau must be > 0 but was 0"):
        run_to_dir(scenario_from_dict(doc), tmp_path)
    assert "tau must be > 0 but was 0" in (tmp_path / "fmu.log").read_text()


@pytest.mark.parametrize("fixture", ["ball2", "ball3"])
def test_terminate_simulation_ends_the_run_with_results_kept(fixture, request, tmp_path):
    """The ball asks for termination at its second impact (t = 0.4515 + 2 * 0.7 * 0.4515 s)."""
    fmu = request.getfixturevalue(fixture)
    doc = {"name": "ball", "duration": 3.0,
           "plant": {"kind": "fmu", "fmu": str(fmu), "fmu_kind": "me", "parameters": {"max_bounces": 2},
                     "fmu_logging": True,
                     "mapping": {"input": "a_in", "input_kind": "command", "beta": "h", "dp": None,
                                 "p_a": None, "p_b": None}},
           "reference": {"nominal": 0.0},
           "controller": {"kind": "lead", "lead": {"K": 1e-12, "z0": 0.9, "p0": 0.5}},
           "sensor": {"dac_bits": 24}, "outputs": {"plots": False}}
    s = run_to_dir(scenario_from_dict(doc), tmp_path)
    t2 = math.sqrt(2 / 9.81) * (1 + 2 * 0.7)
    assert s["status"] == "fault"
    assert "requested termination" in s["message"]
    assert s["fault_time_s"] == pytest.approx(t2, abs=1 / 91 + 1e-9)
    assert len(_column(tmp_path, "t_s")) > 90
    assert "terminating" in (tmp_path / "fmu.log").read_text()
