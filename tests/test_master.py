"""Multi-rate timing, ZOH, faults and partial results of the co-simulation master."""
import json
import math

import numpy as np
import pytest

from cosim.master import Master
from cosim.scenario import scenario_from_dict
from cosim_fakes import FakePlant

LEAD = {"K": 0.05, "z0": 0.96, "p0": 0.6}


def _scenario(**kw):
    doc = {"name": "fake", "duration": 0.5, "plant": {"kind": "fmu", "fmu": "unused.fmu",
           "mapping": {"input_kind": "command"}},
           "reference": {"nominal": 600, "components": [{"kind": "step", "amplitude": 20, "time": 0.0}]},
           "controller": {"kind": "lead", "lead": LEAD},
           "analog": {"kp": 1.5e-5, "dp_gain": 4e4}}
    doc.update(kw)
    return scenario_from_dict(doc)


def test_controller_updates_every_fine_ratio_steps_and_holds_between():
    sc = _scenario()
    plant = FakePlant()
    res = Master(sc, plant=plant).setup().run()
    assert res.status == "ok"
    calls = np.array(plant.calls)
    N = sc.rates.fine_ratio
    n_ctrl = int(round(sc.duration * sc.rates.control_hz))
    assert len(calls) == n_ctrl * N
    assert np.allclose(calls[:, 1], sc.Ts / N)
    u = calls[:, 2].reshape(n_ctrl, N)
    # ZOH: the input is constant over each controller period ...
    assert np.all(u == u[:, :1])
    # ... and it is exactly the D/A output recorded at that controller instant
    rec = res.recorder
    assert np.array_equal(u[:, 0], rec.column("u_dac_V")[:n_ctrl])
    # time stamps: fine step k of period j starts at j*T + k*h
    t = calls[:, 0].reshape(n_ctrl, N)
    assert np.allclose(t[:, 0], np.arange(n_ctrl) * sc.Ts, atol=1e-9)
    assert len(rec.column("t_s")) == n_ctrl + 1


def test_encoder_truncates_and_dac_quantises():
    sc = _scenario()
    res = Master(sc, plant=FakePlant()).setup().run()
    rec = res.recorder
    beta = rec.column("beta_rad")
    counts = rec.column("beta_counts")
    assert np.array_equal(counts, np.floor(beta / (2 * math.pi / 4000)))
    lsb = 20.0 / 4096                          # 12-bit offset binary: code 2048 = 0 V
    codes = (rec.column("u_dac_V") + 10.0) / lsb
    assert np.allclose(codes, np.round(codes), atol=1e-6)
    u = rec.column("u_ctrl_V")
    inside = np.abs(u) < 10.0 - lsb
    assert np.all(np.abs(rec.column("u_dac_V")[inside] - u[inside]) <= lsb / 2 + 1e-12)


def test_computation_delay_shifts_the_output_by_one_sample():
    sc = _scenario(sensor={"delay": 1})
    res = Master(sc, plant=FakePlant()).setup().run()
    rec = res.recorder
    u, udac = rec.column("u_ctrl_V"), rec.column("u_dac_V")
    assert udac[0] == pytest.approx(0.0, abs=1e-2)
    assert np.allclose(udac[1:], u[:-1], atol=20 / 4095)


def test_analog_loop_runs_at_every_fine_step():
    sc = _scenario(plant={"kind": "fmu", "fmu": "x.fmu"})  # valve input: master closes eq. 8

    class DpPlant(FakePlant):
        def step(self, h, u_values):
            self.dp += h * 500.0 * u_values[0] * 1e4
            return super().step(h, u_values)

    plant = DpPlant()
    Master(sc, plant=plant).setup().run()
    calls = np.array(plant.calls)
    # within a controller period the valve voltage changes at every fine step (feedback on dp)
    v = calls[:100, 2]
    assert len(np.unique(v)) > 50


def test_fmu_error_ends_run_and_keeps_partial_results(tmp_path):
    sc = _scenario(duration=1.0)
    master = Master(sc, plant=FakePlant(fail_at=0.3))
    res = master.setup().run()
    assert res.status == "fault"
    assert "fmi2Error" in res.message
    assert 0.29 < res.fault_time < 0.31
    assert 0.28 < res.recorder.column("t_s")[-1] <= 0.31


def test_nan_output_is_a_fault():
    res = Master(_scenario(), plant=FakePlant(nan_at=0.2)).setup().run()
    assert res.status == "fault" and "not finite" in res.message


def test_leaving_the_stroke_is_a_fault():
    sc = _scenario(plant={"kind": "fmu", "fmu": "x", "mapping": {"input_kind": "command"},
                          "stroke_counts": [500, 700]},
                   controller={"kind": "lead", "lead": {"K": -0.5, "z0": 0.9, "p0": 0.5}})
    res = Master(sc, plant=FakePlant()).setup().run()
    assert res.status == "fault" and "left the stroke" in res.message


def test_fault_summary_and_results_written(tmp_path, monkeypatch):
    sc = _scenario(duration=1.0)
    import cosim.master
    import cosim.runner as runner

    # the runner makes its Master in cosim.isolation.run_master (built-in plant: in this process)
    monkeypatch.setattr(cosim.master, "Master", lambda s, **kw: Master(s, plant=FakePlant(fail_at=0.4), **kw))
    summary = runner.run_to_dir(sc, tmp_path, isolate="never")  # the fake plant lives in this process
    assert summary["status"] == "fault"
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["status"] == "fault" and doc["fault_time_s"] == pytest.approx(0.4, abs=0.02)
    lines = (tmp_path / "results.csv").read_text().splitlines()
    assert lines[0].startswith("t_s,ref_counts,beta_counts")
    assert 30 < len(lines) < 40  # about 0.4 s at 91 Hz
    assert (tmp_path / "tracking.png").exists()
    assert not list(tmp_path.glob(".*.tmp"))


def test_seeded_noise_is_deterministic():
    sc = _scenario(noise_counts=2.0, seed=11)
    a = Master(sc, plant=FakePlant()).setup().run().recorder.column("beta_counts")
    b = Master(sc, plant=FakePlant()).setup().run().recorder.column("beta_counts")
    assert np.array_equal(a, b)
    c = Master(_scenario(noise_counts=2.0, seed=12), plant=FakePlant()).setup().run().recorder.column("beta_counts")
    assert not np.array_equal(a, c)


def test_stroke_limits_are_kept_per_parameter_set():
    """The master keeps the stroke limits per parameter set: each set gets its own numbers."""
    from cosim import master
    from models.parameters import ParameterSet
    from models.trim import stroke_range_counts

    a = ParameterSet.paper()
    b = a.with_overrides({"stroke": 0.9 * a["stroke"]})
    master._STROKE_CACHE.clear()
    assert master._stroke_range_counts(a) == stroke_range_counts(a)
    assert master._stroke_range_counts(b) == stroke_range_counts(b) != stroke_range_counts(a)
    assert master._stroke_range_counts(a) == stroke_range_counts(a) and len(master._STROKE_CACHE) == 2
