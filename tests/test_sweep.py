"""Sweeps: Dask cluster vs local run, failed cases, resume, bad files, plots."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.sweeps import SweepError, parse_sweep, plot_table, run_sweep

BASE = {"duration": 1.0, "outputs.plots": False, "reference.components": [
    {"kind": "sine", "amplitude": 30.0, "frequency": 1.0}]}


def _sweep(grid):
    return parse_sweep({"scenario": "paper-fig7", "base": dict(BASE), "grid": grid})


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    sw = _sweep({"reference.nominal": [400.0, 700.0], "plant.parameters.m_arm": [1.5, 500.0]})
    res = run_sweep(sw, out, workers=2, progress=False)
    return sw, out, res


def test_failed_case_is_recorded_and_the_rest_complete(local_run):
    sw, out, res = local_run
    df = pd.read_parquet(out / "sweep.parquet")
    assert len(df) == 4 and res["ran"] == 4
    bad = df[df["param:plant.parameters.m_arm"] == 500.0]
    good = df[df["param:plant.parameters.m_arm"] == 1.5]
    assert (bad["status"] == "error").all()
    assert bad["message"].str.contains("trim").all()
    assert (good["status"] == "ok").all() and good["rms_error_before_counts"].notna().all()
    assert res["failed"] == 2
    csv = pd.read_csv(out / "sweep.csv")
    assert list(csv["case"]) == list(df["case"])


def test_dask_cluster_gives_the_same_table(local_run, tmp_path):
    from dask.distributed import LocalCluster

    sw, out, _ = local_run
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        run_sweep(sw, tmp_path, scheduler=cluster.scheduler_address, progress=False)
    a = pd.read_parquet(out / "sweep.parquet")
    b = pd.read_parquet(tmp_path / "sweep.parquet")
    cols = [c for c in a.columns if c not in ("case_wall_s", "wall_time_s", "real_time_factor")]
    pd.testing.assert_frame_equal(a[cols], b[cols])


def test_resume_runs_only_missing_cases(local_run, tmp_path):
    sw, out, _ = local_run
    import shutil

    shutil.copytree(out, tmp_path / "s")
    cases = sorted((tmp_path / "s" / "cases").glob("*.json"))
    cases[1].unlink()
    res = run_sweep(sw, tmp_path / "s", workers=1, progress=False)
    assert res["ran"] == 1 and res["skipped"] == 3
    assert len(pd.read_parquet(tmp_path / "s" / "sweep.parquet")) == 4


def test_plot_of_a_metric(local_run, tmp_path):
    _, out, _ = local_run
    png = tmp_path / "m.png"
    plot_table(out / "sweep.parquet", "reference.nominal", "rms_error_before_counts", png)
    assert png.stat().st_size > 1000
    with pytest.raises(SweepError, match="available"):
        plot_table(out / "sweep.parquet", "nope", "rms_error_before_counts", png)


def test_random_sample_is_seeded():
    doc = {"scenario": "paper-fig7", "random": {"n": 5, "seed": 3, "params": {
        "plant.parameters.kp": {"low": 1e-5, "high": 2e-5}, "controller.order": {"choices": [2, 3]}}}}
    a, b = parse_sweep(doc), parse_sweep(doc)
    assert a["cases"] == b["cases"] and len(a["cases"]) == 5
    assert all(1e-5 <= c["plant.parameters.kp"] <= 2e-5 for c in a["cases"])


@pytest.mark.parametrize("doc, fragment", [
    ({"grid": {"controller.order": [2]}}, "scenario"),
    ({"scenario": "paper-fig7", "grid": {"controller.ordr": [2]}}, "controller.ordr"),
    ({"scenario": "paper-fig7", "grid": {"controller.order": "2"}}, "grid.controller.order"),
    ({"scenario": "paper-fig7", "grid": {"controller.forgetting": [1.5]}}, "controller.forgetting"),
    ({"scenario": "paper-fig7", "gird": {}}, "gird"),
    ({"scenario": "nope"}, "scenario: 'nope'"),
    ({"scenario": "paper-fig7", "random": {"n": 0, "params": {"x": {"low": 0, "high": 1}}}}, "random.n"),
    ({"scenario": "paper-fig7", "random": {"n": 2, "params": {"controller.order": {"lo": 1}}}},
     "random.params.controller.order"),
])
def test_bad_sweep_files_name_the_key(doc, fragment):
    with pytest.raises(SweepError) as exc:
        parse_sweep(doc)
    assert fragment in str(exc.value)


def test_cli_bad_sweep_exit_code_2(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('scenario = "paper-fig7"\n[grid]\n"controller.order" = ["two"]\n')
    exe = Path(sys.executable).with_name("pneumo")
    proc = subprocess.run([str(exe), "sweep", str(f), "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert proc.returncode == 2 and "controller.order" in proc.stderr and "Traceback" not in proc.stderr


def test_reused_fmu_instance_gives_the_same_numbers_and_forgets_parameters():
    """One extracted FMU serves several cases (reset between them) exactly like fresh ones."""
    import warnings

    from cosim.master import Master
    from cosim.scenario import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario("paper-fig7")
    sc.duration = 1.5
    heavy = sc.model_copy(deep=True)
    heavy.plant.parameters = {"p_supply": 7.0e5}
    heavy.reference.nominal = 400.0
    fresh = Master(sc).setup().run().recorder
    cache = {}
    r1 = Master(sc, plant_cache=cache).setup().run().recorder
    plant = next(iter(cache.values()))[0]
    r2 = Master(heavy, plant_cache=cache).setup().run().recorder
    assert next(iter(cache.values()))[0] is plant  # the same instance
    r3 = Master(sc, plant_cache=cache).setup().run().recorder
    for r in (r1, r3):
        assert np.array_equal(r.data[: r.n], fresh.data[: fresh.n], equal_nan=True)
    assert not np.array_equal(r2.data[: r2.n], fresh.data[: fresh.n], equal_nan=True)
    plant.close()
