"""The Python API (cosim.load_scenario / simulate / sweep, Result): the same numbers as the CLI."""
import json

import numpy as np
import pytest
from matplotlib.figure import Figure

import cosim
from cosim.runner import run_to_dir


def test_load_scenario_with_dotted_overrides():
    sc = cosim.load_scenario("paper-fig7", {"duration": 3.0, "controller.forgetting": 0.99,
                                            "plant.parameters.J": 0.25})
    assert sc.duration == 3.0 and sc.controller.forgetting == 0.99 and sc.plant.parameters["J"] == 0.25
    with pytest.raises(cosim.ScenarioError, match="controller.forgeting: unknown key"):
        cosim.load_scenario("paper-fig7", {"controller.forgeting": 0.99})


def test_simulate_writes_nothing_and_matches_pneumo_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sc = cosim.load_scenario("paper-fig7", {"duration": 6.0})
    res = cosim.simulate(sc)
    assert list(tmp_path.iterdir()) == []           # nothing written
    assert res.status == "ok" and res.summary["verdict"] in ("tracks", "degraded")
    df = res.to_dataframe()
    assert df.attrs["units"]["beta_counts"] == "counts" and len(df) == res.recorder.n
    # the CLI path gives the same samples and summary numbers (deterministic)
    cli = run_to_dir(sc, tmp_path / "cli", plots=False)
    csv = np.genfromtxt(tmp_path / "cli" / "results.csv", delimiter=",", names=True)
    np.testing.assert_allclose(csv["beta_counts"], df["beta_counts"].to_numpy())
    assert cli["rms_error_after_counts"] == pytest.approx(res.summary["rms_error_after_counts"], rel=1e-12)
    out = res.save(tmp_path / "api")
    assert (out / "results.csv").read_bytes() == (tmp_path / "cli" / "results.csv").read_bytes()
    assert {"tracking.png", "estimates.png", "summary.json", "fmu.log"} <= {p.name for p in out.iterdir()}
    assert json.loads((out / "summary.json").read_text())["verdict"] == res.summary["verdict"]


def test_figures_are_returned_not_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = cosim.simulate(cosim.load_scenario("paper-fig7", {"duration": 6.0}))
    fig = res.plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 3
    own = Figure()
    ax = own.subplots()
    assert res.plot(ax=ax) is own and len(ax.lines) == 3   # desired, output, the switch
    assert isinstance(res.plot_estimates(), Figure)
    assert list(tmp_path.iterdir()) == []


def test_sweep_returns_the_table(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('scenario = "paper-fig7"\n[base]\nduration = 2.0\n"outputs.plots" = false\n'
                 '[grid]\n"controller.forgetting" = [0.95, 0.99]\n')
    table = cosim.sweep(f, workers=1, out_dir=tmp_path / "out")
    assert len(table) == 2 and set(table["status"]) == {"ok"}
    assert sorted(table["param:controller.forgetting"]) == [0.95, 0.99]
    assert (tmp_path / "out" / "sweep.parquet").exists()
