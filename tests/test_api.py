"""The Python API (cosim.load_scenario / simulate / sweep, Result): the same numbers as the CLI."""
import json
import re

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
    # every panel into the user's axes (a sequence), the switch at 5 s marked and labelled
    mine = Figure()
    axes = mine.subplots(3, 1, sharex=True)
    assert res.plot(ax=axes) is mine
    assert [len(a.lines) for a in axes] == [3, 2, 3]
    assert "adaptation on (5 s)" in [t.get_text() for t in axes[0].get_legend().get_texts()]
    est = Figure().subplots(3, 1)
    res.plot_estimates(ax=est)
    assert [ln.get_xdata()[0] for ln in est[2].lines if ln.get_linestyle() == "--"] == [5.0]
    with pytest.raises(ValueError, match="sequence of 3 Axes"):
        res.plot(ax=Figure().subplots(2, 1))
    assert list(tmp_path.iterdir()) == []


def test_plot_show_puts_a_pyplot_figure_on_screen(monkeypatch):
    """``plot(show=True)`` makes a pyplot-managed figure and calls ``pyplot.show`` (a script's
    window); without ``show`` pyplot keeps nothing."""
    import matplotlib.pyplot as plt

    res = cosim.simulate(cosim.load_scenario("paper-fig7", {"duration": 6.0}))
    plt.close("all")
    shown = []
    monkeypatch.setattr(plt, "show", lambda *a, **k: shown.append(plt.get_fignums()))
    res.plot()
    assert plt.get_fignums() == [] and shown == []
    fig = res.plot(show=True)
    assert shown == [[fig.number]]
    plt.close("all")


def test_sweep_returns_the_table(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('scenario = "paper-fig7"\n[base]\nduration = 2.0\n"outputs.plots" = false\n'
                 '[grid]\n"controller.forgetting" = [0.95, 0.99]\n')
    table = cosim.sweep(f, workers=1, out_dir=tmp_path / "out")
    assert len(table) == 2 and set(table["status"]) == {"ok"}
    assert sorted(table["param:controller.forgetting"]) == [0.95, 0.99]
    assert (tmp_path / "out" / "sweep.parquet").exists()


def test_pneumo_run_show_opens_the_figures(tmp_path, monkeypatch, capsys):
    """``pneumo run FILE --out DIR --show`` writes the run, then shows tracking and estimates
    through pyplot."""
    import matplotlib.pyplot as plt

    from pneumo_cli.cli import main
    from cosim.scenario import SCENARIO_DIR

    text = (SCENARIO_DIR / "paper-fig7.toml").read_text().replace("duration = 20.0", "duration = 6.0")
    (tmp_path / "short.toml").write_text(text)
    plt.close("all")
    shown = []
    monkeypatch.setattr(plt, "show", lambda *a, **k: shown.append(
        [plt.figure(n).axes[0].get_title() for n in plt.get_fignums()]))
    assert main(["run", str(tmp_path / "short.toml"), "--out", str(tmp_path / "o"), "--show", "--no-progress"]) == 0
    assert (tmp_path / "o" / "tracking.png").exists()
    assert shown == [["paper-fig7: nominal beta = 600 counts", "paper-fig7: online estimates (eq. 16-17)"]]
    plt.close("all")


def test_the_namespace_shows_the_api_and_its_docstrings_explain_every_argument():
    import inspect

    assert [n for n in dir(cosim) if not n.startswith("_")] == sorted(cosim.__all__)
    for fn in (cosim.simulate, cosim.load_scenario, cosim.sweep, cosim.Result.plot):
        doc = inspect.getdoc(fn)
        for name in inspect.signature(fn).parameters:
            if name != "self":
                assert re.search(rf"^{name} :", doc, re.M), f"{fn.__qualname__}: argument {name} not explained"
    assert "plant_s" in inspect.getdoc(cosim.simulate)      # what profile=True gives
