"""The typed run results (cosim.result), the report's inputs (studies.report_inputs) and the
protocols the master calls (cosim.protocols)."""
import dataclasses
import json
import math

import numpy as np
import pytest

from cosim.recorder import Recorder
from cosim.result import RunResult
from cosim.scenario import load_scenario
from cosim.summary import number
from studies.report_inputs import ScenarioRun, lattice_J, read_series


def _run(**kw):
    sc = load_scenario("paper-fig7")
    rec = Recorder([("t_s", "s", "time")], 4)
    return RunResult(sc, rec, "ok", **kw)


def test_run_result_is_frozen_and_replace_keeps_the_rest():
    run = _run(message="", warnings=["w"])
    with pytest.raises(dataclasses.FrozenInstanceError):
        run.offline = {}  # type: ignore[misc]
    new = run.replace(offline={"error": "no data"})
    assert new.offline == {"error": "no data"} and run.offline == {}
    assert new.warnings == ["w"] and new.scenario is run.scenario and new.recorder is run.recorder


def test_summary_number_reads_none_as_nan():
    assert math.isnan(number(None))
    assert number(3) == 3.0 and isinstance(number(3), float)


def _write_run(folder, summary):
    folder.mkdir()
    (folder / "summary.json").write_text(json.dumps(summary))
    (folder / "results.csv").write_text("t_s,beta_counts,ref_counts,u_ctrl_V\n0,10,12,0.5\n0.011,11,12,0.25\n")


def test_scenario_run_reads_its_lattice_and_variants(tmp_path):
    own = {"lattice_J": {"1": 9.0, "2": 1.0}, "lattice_theta": {}, "lattice_equations": 294}
    var = {"status": "ok", "lattice_J": {"1": 5.0, "2": 2.5}}
    _write_run(tmp_path / "run", {"scenario": "paper-fig5", "offline": own, "variants": {"200": var}})
    run = ScenarioRun.read("paper-fig5", tmp_path / "run")
    assert lattice_J(run.lattice()) == {1: 9.0, 2: 1.0}
    assert lattice_J(run.lattice(variant=200)) == {1: 5.0, 2: 2.5}
    with pytest.raises(ValueError, match=r"beta = 300 counts.*it has 200.*compare_nominal"):
        run.lattice(variant=300.0)


def test_series_is_the_error_beta_minus_reference(tmp_path):
    _write_run(tmp_path / "run", {})
    ser = read_series(tmp_path / "run")
    np.testing.assert_allclose(ser["e"], [-2.0, -1.0])
    np.testing.assert_allclose(ser["u"], [0.5, 0.25])
    assert set(ser) == {"t", "e", "u", "y", "r"}


def test_master_builds_its_result_in_one_go():
    """plant_info, warnings and events are the run's, set at construction (the result is frozen)."""
    from cosim.master import Master
    from cosim.scenario import scenario_from_dict
    from cosim_fakes import FakePlant

    sc = scenario_from_dict({
        "name": "fake", "duration": 0.5,
        "plant": {"kind": "fmu", "fmu": "unused.fmu", "mapping": {"input_kind": "command"}},
        "reference": {"nominal": 600, "components": [{"kind": "step", "amplitude": 20, "time": 0.0}]},
        "controller": {"kind": "lead", "lead": {"K": 0.05, "z0": 0.96, "p0": 0.6}},
        "events": [{"time": 0.2, "set": {"reference.nominal": 610}}]})
    res = Master(sc, plant=FakePlant()).setup().run(profile=True)
    assert res.status == "ok" and res.recorder.n > 10
    assert res.plant_info == {"kind": "fmu", "interface": "FakePlant"}
    assert [e["set"] for e in res.events] == [{"reference.nominal": 610}]
    assert res.events[0]["applied_at_s"] >= 0.2
    assert set(res.profile) == {"plant_s", "controller_s", "total_s", "other_s"}
    assert res.offline == {} and res.fmu_log is None
