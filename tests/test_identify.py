import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from controller import identify
from cosim.identify_io import load_columns
from pneumo_cli.cli import main
from _ctrl_helpers import closed_loop_lead

ROOT = Path(__file__).resolve().parents[1]


def _write_csv(p, u, y):
    with open(p, "w") as fh:
        fh.write("t,u_volts,y_counts\n")
        for k in range(len(u)):
            fh.write(f"{k / 91:.6f},{float(u[k])!r},{float(y[k])!r}\n")
    return p


@pytest.fixture()
def data_csv(tmp_path):
    u, y, a, b = closed_loop_lead(1e-4, 0.02, 600, seed=1, truncate=False, dither=0.5)
    return _write_csv(tmp_path / "data.csv", u, y), a, b


def test_identify_api(data_csv):
    p, a, b = data_csv
    u, y = load_columns(p, "u_volts", "y_counts")
    res = identify(u, y, 3, forgetting=0.98, lattice_nmax=4, P0=1e4)
    np.testing.assert_allclose(np.r_[res.theta_a, res.theta_b], np.r_[a, b], rtol=1e-6)
    assert res.theta_history.shape == (600, 6)
    assert set(res.lattice_J) == {1, 2, 3, 4}
    assert res.lattice_J[3] < 1e-10 * res.lattice_J[1]


def test_cli_json_and_plot(data_csv, tmp_path, capsys):
    p, a, b = data_csv
    png = tmp_path / "fig.png"
    rc = main(["identify", str(p), "--input", "u_volts", "--output", "y_counts", "--order", "3",
               "--forgetting", "0.98", "--lattice", "4", "--json", "--plot", str(png),
               "--detrend", "none"])   # exact ARX data about 600 counts: the exact fit needs them as they are
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(doc["theta"]["a"], a, rtol=1e-5)
    assert set(doc["lattice_J"]) == {"1", "2", "3", "4"}
    assert png.stat().st_size > 0 and (tmp_path / "fig_lattice.png").stat().st_size > 0
    hist = np.loadtxt(doc["theta_history_file"], delimiter=",", skiprows=1)
    assert hist.shape == (600, 7)
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".tmp_")]
    rc = main(["identify", str(p), "--input", "u_volts", "--output", "y_counts", "--order", "2",
               "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert doc["theta_history_file"] is None and len(doc["theta_history"]) == 600
    rc = main(["identify", str(p), "--input", "u_volts", "--output", "y_counts", "--order", "2"])
    assert rc == 0 and "a_i" in capsys.readouterr().out


def _bad(tmp_path, text):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("case,match", [
    ("missing", "available columns: 'u', 'y'"),
    ("nonnum", "row 3"),
    ("few", "need at least 15"),
    ("forget", "forgetting must be in"),
    ("forget0", "forgetting must be in"),
])
def test_cli_bad_input(tmp_path, capsys, case, match):
    good = "u,y\n" + "".join(f"{k % 3},{k}\n" for k in range(40))
    args = ["--input", "u", "--output", "y", "--order", "2"]
    if case == "missing":
        path, args = _bad(tmp_path, good), ["--input", "volts", "--output", "y", "--order", "2"]
    elif case == "nonnum":
        path = _bad(tmp_path, "u,y\n1,2\n3,4\n5,abc\n")
    elif case == "few":
        path, args = _bad(tmp_path, "u,y\n" + "1,2\n" * 10), args[:-1] + ["3"]
    elif case == "forget":
        path, args = _bad(tmp_path, good), args + ["--forgetting", "1.5"]
    else:
        path, args = _bad(tmp_path, good), args + ["--forgetting", "0"]
    rc = main(["identify", path] + args)
    err = capsys.readouterr().err
    assert rc == 2
    assert match in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_cli_subprocess_bad_input(tmp_path):
    exe = ROOT / ".venv" / "bin" / "pneumo"
    path = _bad(tmp_path, "u,y\n1,2\n")
    proc = subprocess.run([str(exe), "identify", path, "--input", "u", "--output", "nope",
                           "--order", "2"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "'nope' not found" in proc.stderr


def test_detrend_mean_removes_the_operating_point(tmp_path, capsys):
    """Data recorded around 600 counts: without detrending the pre-windowed start dominates J_N."""
    import json

    import numpy as np

    from pneumo_cli.cli import main

    rng = np.random.default_rng(0)
    a, b = [-1.5, 0.7], [0.5, 0.3]
    u = rng.standard_normal(400)
    y = np.zeros(400)
    for k in range(2, 400):
        y[k] = -a[0] * y[k - 1] - a[1] * y[k - 2] + b[0] * u[k - 1] + b[1] * u[k - 2]
    f = tmp_path / "d.csv"
    np.savetxt(f, np.column_stack([u + 1.0, y + 600.0]), delimiter=",", header="u,y", comments="")
    out = {}
    for mode in ("none", "mean"):
        assert main(["identify", str(f), "--input", "u", "--output", "y", "--order", "2",
                     "--lattice", "2", "--json", "--detrend", mode]) == 0
        out[mode] = json.loads(capsys.readouterr().out)
    assert out["mean"]["lattice_J"]["2"] < 1e-3 * out["none"]["lattice_J"]["2"]


def test_cli_lattice_window_is_documented_and_exact(data_csv, capsys):
    p, a, b = data_csv
    from test_lattice import batch_J_cov
    u, y = load_columns(p, "u_volts", "y_counts")
    for window in ("covariance", "prewindowed"):
        rc = main(["identify", str(p), "--input", "u_volts", "--output", "y_counts", "--order", "2",
                   "--lattice", "4", "--window", window, "--json", "--detrend", "none"])
        assert rc == 0
        doc = json.loads(capsys.readouterr().out)
        assert doc["lattice_window"] == window
        if window == "covariance":
            for m in range(1, 5):
                assert doc["lattice_J"][str(m)] == pytest.approx(batch_J_cov(u, y, m, 4, 1.0)[0], rel=1e-9)
    with pytest.raises(SystemExit):
        main(["identify", "--help"])
    out = capsys.readouterr().out
    assert "--window" in out and "k = NMAX" in out and "covariance" in out


def test_cli_history_refuses_to_overwrite_its_input(data_csv, tmp_path, capsys):
    p, _, _ = data_csv
    before = p.read_bytes()
    rc = main(["identify", str(p), "--input", "u_volts", "--output", "y_counts", "--order", "2",
               "--history", str(p)])
    assert rc == 2
    assert "input data file" in capsys.readouterr().err
    # a plot whose implied history file is the input is refused too
    q = tmp_path / "x_theta_history.csv"
    q.write_bytes(before)
    rc = main(["identify", str(q), "--input", "u_volts", "--output", "y_counts", "--order", "2",
               "--plot", str(tmp_path / "x.png")])
    assert rc == 2
    assert p.read_bytes() == before and q.read_bytes() == before


def _section5_closed_loop(N=3640, Ts=1 / 91, J_hat=1.6e-4, tau=0.0143):
    """Closed loop with the fixed lead on the exact section-5 model behind a truncating
    encoder and the 12-bit D/A (the paper-order3 set-up before the switch)."""
    from controller import DAC, design_lead, reduced_arma

    a, b = reduced_arma(J_hat, tau, Ts)
    lead, dac = design_lead(J_hat, tau, Ts, u_limit=10.0), DAC()
    n = len(a)
    y, u = np.zeros(N), np.zeros(N)
    yq, ref = np.zeros(N), 600.0 + 70.0 * np.sin(2 * np.pi * 1.0 * np.arange(N) * Ts)
    y[:] = 600.0
    for k in range(N):
        if k >= n:
            y[k] = -sum(a[i] * y[k - 1 - i] for i in range(n)) + sum(b[i] * u[k - 1 - i] for i in range(n)) \
                + 600.0 * (1 + sum(a))
        yq[k] = np.floor(y[k])
        u[k] = dac.quantize(lead.step(yq[k] - ref[k]))
    return u, yq, ref, a


@pytest.mark.parametrize("est", ["robust", "bcls", "structured-iv"])
def test_identify_drives_the_estimators_like_the_adaptive_loop(est):
    """identify(estimator=...) feeds the estimator the regressor, the new output and (for IV)
    the reference lags exactly as the adaptive controller does; the result is the estimator's."""
    from controller import ArmaRegressor
    from controller.estimators import make_estimator

    u, y, ref, a_true = _section5_closed_loop(N=900)
    res = identify(u, y, 3, forgetting=0.98, estimator=est, reference=ref, P0=1e4)
    e = make_estimator(est, 3, 1 / 91, forgetting=0.98, P0=1e4)
    reg, z = ArmaRegressor(3), [0.0] * getattr(e, "reference_lags", 0)
    for k in range(len(u)):
        if k > 0:
            e.update(reg.phi, y[k], z) if z else e.update(reg.phi, y[k])
        reg.push(y[k], u[k])
        if z:
            z.insert(0, ref[k])
            z.pop()
    np.testing.assert_array_equal(np.r_[res.theta_a, res.theta_b], e.theta)
    assert np.all(np.isfinite(res.theta_history))


def test_iv_estimators_need_the_reference():
    u, y, ref, _ = _section5_closed_loop(N=200)
    with pytest.raises(ValueError, match="--reference COL"):
        identify(u, y, 3, estimator="iv")


def test_cli_lattice_reports_the_order_against_the_encoder_noise_floor(tmp_path, capsys):
    """Order-3 data (eq. 18) read through the truncating encoder, with motion large enough in
    counts for the third pole to stand out of the noise: J_N reaches its quantisation floor at
    order 3, which the CLI reports (text and JSON). (With J_hat = 1e-4 the motion is ten times
    smaller and order 2 is already at its floor: the data support no more.)"""
    u, y, a, b = closed_loop_lead(1e-5, 0.02, 600, seed=1, truncate=True, dither=0.5)
    p = _write_csv(tmp_path / "q.csv", u, y)
    args = ["identify", str(p), "--input", "u_volts", "--output", "y_counts", "--order", "3", "--lattice", "5",
            "--detrend", "none"]
    assert main(args + ["--json"]) == 0
    floor = json.loads(capsys.readouterr().out)["lattice_noise_floor"]
    assert floor["ratio"]["1"] > 10 and floor["ratio"]["2"] > 1.2
    assert floor["order"] == 3 and floor["ratio"]["3"] <= 1.2
    assert main(args) == 0
    assert "order supported by the data (J_N within 1.2 x its noise floor): 3" in capsys.readouterr().out


def test_identify_detrends_by_default_and_says_so_on_paper_fig3(tmp_path, capsys):
    """paper-fig3's data sit at ~587 counts: identified as they are, the offset is absorbed into
    the estimates (a2 = 0.04 measured); detrended (the default) a2 = 0.88, close to the double
    integrator's 1 minus its lag. Each run says what it did with the offset."""
    import warnings

    from cosim.runner import run_to_dir
    from cosim.scenario import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the 50 Hz component's Nyquist warning
        sc = load_scenario("paper-fig3")
    run_to_dir(sc, tmp_path / "fig3", plots=False)
    data = str(tmp_path / "fig3" / "results.csv")
    args = ["identify", data, "--input", "u_ctrl_V", "--output", "beta_counts", "--order", "2", "--json"]
    docs = {}
    for mode in (None, "mean", "none"):
        assert main(args + ([] if mode is None else ["--detrend", mode])) == 0
        docs[mode] = json.loads(capsys.readouterr().out)
    assert docs[None] == docs["mean"] and docs[None]["detrend"]["mode"] == "mean"
    assert docs["mean"]["theta"]["a"][1] > 0.8
    assert docs["none"]["theta"]["a"][1] < 0.2
    assert docs["mean"]["detrend"]["mean"]["beta_counts"] > 500
    assert any("removed its mean" in n and "'beta_counts'" in n for n in docs["mean"]["detrend"]["notes"])
    assert any("left in" in n for n in docs["none"]["detrend"]["notes"])
    assert main(args[:-1] + ["--detrend", "none"]) == 0
    assert "note: column 'beta_counts' has a mean of" in capsys.readouterr().out
