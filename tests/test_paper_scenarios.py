"""The paper's scenarios on the built-in plant FMU, checked against its qualitative results.

Bounds are stated with the figures they guard (measured values in the issue notes):
order 2 stable at beta = 300 and 600 (Fig. 6-7), a steady offset from gravity, adaptation from the
switch time, order 3 "at best marginally stable", MRAC worse than pole placement, and the
lattice J_N of Fig. 5 (order 2 much better than 1, little gained from 3 to 4).
"""
import warnings

import numpy as np
import pandas as pd
import pytest

from cosim.master import Master
from cosim.runner import run_scenario
from cosim.scenario import load_scenario
from studies.report import gravity_ensemble


def _load(name, **params):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario(name)
    sc.plant.parameters.update(params)
    sc.outputs.plots = False
    return sc


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    base = tmp_path_factory.mktemp("paper")
    for key, name, params in [("fig6", "paper-fig6", {}), ("fig7", "paper-fig7", {}),
                              ("order3", "paper-order3", {}), ("mrac", "paper-mrac", {}),
                              ("fig5", "paper-fig5", {})]:
        d = base / key
        out[key] = (run_scenario(_load(name, **params), d), d)
    return out


@pytest.mark.parametrize("key", ["fig6", "fig7"])
def test_order2_adaptive_is_stable_at_300_and_600(runs, key):
    s, _ = runs[key]
    assert s["status"] == "ok" and s["verdict"] == "tracks", s["criteria"]["reasons"]
    assert s["stable"]
    assert s["controller_status"]["n_fallbacks"] == 0
    # tracking after adaptation no worse than with the lead (measured ~18-24 vs ~30 counts)
    assert s["rms_error_after_counts"] < 1.1 * s["rms_error_before_counts"]
    assert s["rms_error_after_counts"] < 40.0


def test_steady_offset_is_from_gravity():
    """The closed loop through the 1-count encoder is sensitive to round-off: one run's offset moves by
    about 2 counts when m_arm changes by 1e-9 relative or the CPU's libm/BLAS differ (measured -2.3 to
    -5.7 with gravity, -1.9 to +0.9 without). So the claim is checked on the means of the report's
    small ensembles (studies.report.gravity_ensemble), not on one trajectory."""
    ens = gravity_ensemble()
    with_g, without = np.mean(ens["gravity"]), np.mean(ens["none"])
    assert with_g < -3.0             # the arm sags below the reference (gravity pulls beta down)
    assert with_g < without - 2.0    # and by more than the no-gravity runs' offset


def test_adaptation_starts_at_switch_time(runs):
    _, d = runs["fig7"]
    df = pd.read_csv(d / "results.csv")
    before, after = df[df.t_s < 5.0], df[df.t_s >= 5.0]
    assert (before.adapting == 0).all() and (after.adapting == 1).all()
    # the lead's coefficients are fixed before 5 s and re-designed every step after it
    assert before.l1.nunique() == 1 and before.p0.nunique() == 1
    assert after.p0.nunique() > 0.9 * len(after)
    # the estimator already learns during the lead phase, as in the paper's experiments
    assert before.theta_b1.nunique() > 100


def test_order3_is_at_best_marginal(runs):
    o2, o3 = runs["fig7"][0], runs["order3"][0]
    assert o3["rms_error_after_counts"] > 2.0 * o2["rms_error_after_counts"]
    # measured: RMS 3.4x the lead's, excursions +-280 counts (5.5x the lead's)
    assert o3["verdict"] != "tracks"
    assert o3["criteria"]["excursion_ratio"] > 2.0


def test_mrac_is_worse_than_pole_placement(runs):
    pp, mrac = runs["fig7"][0], runs["mrac"][0]
    assert mrac["rms_error_after_counts"] > 1.5 * pp["rms_error_after_counts"]
    # the textbook design (B = B+ B-) always has a controller: the lead is never needed after 5 s
    assert mrac["controller_status"]["n_fallbacks"] == 0
    assert mrac["verdict"] in ("degraded", "unstable")


def test_fig5_lattice_orders(runs):
    """Fig. 5 over the covariance window k = 6..299 (measured, issue 11): J_N = 7978 / 118.5 /
    50.0 / 43.8 at beta = 600 and 12735 / 111.6 / 69.1 / 59.0 at 200 (orders 1-4)."""
    from controller import identify
    from test_lattice import batch_J_cov

    s, d = runs["fig5"]
    ratio32 = {}
    for key, J, sub in (("600", s["offline"]["lattice_J"], d),
                        ("200", s["variants"]["200"]["lattice_J"], d / "beta_200")):
        J = {int(k): v for k, v in J.items()}
        assert J[2] < 0.05 * J[1]                     # order 2 fits far better than order 1
        assert J[3] - J[4] < 0.01 * (J[1] - J[2])     # little is gained from 3 to 4
        assert all(J[m + 1] <= J[m] * (1 + 1e-9) for m in range(1, 6))  # nested least squares
        ratio32[key] = J[3] / J[2]
        # the lattice is batch least squares on the documented window (mean-removed data from 1 s)
        df = pd.read_csv(sub / "results.csv")
        df = df[df.t_s >= 1.0]
        u = (df.u_ctrl_V - df.u_ctrl_V.mean()).to_numpy()[:300]
        y = (df.beta_counts - df.beta_counts.mean()).to_numpy()[:300]
        # (results.csv holds rounded values: the summary's J_N agree with them to the rounding)
        Jc = identify(u, y, 1, lattice_nmax=6).lattice_J
        for m in range(1, 7):
            assert Jc[m] == pytest.approx(batch_J_cov(u, y, m, 6, 1.0)[0], rel=1e-9)
            assert J[m] == pytest.approx(Jc[m], rel=1e-6)
    # the paper: order 3 gains less at beta = 200 than at midstroke
    assert ratio32["200"] > ratio32["600"] + 0.1
    assert s["offline"]["lattice_window"] == "covariance"
    assert (d / "beta_200" / "summary.json").exists()


def test_fig3_warns_and_records_input_output(tmp_path):
    sc = _load("paper-fig3")
    s = run_scenario(sc, tmp_path)
    assert any("Nyquist" in w for w in s["warnings"])
    df = pd.read_csv(tmp_path / "results.csv")
    # output amplitude of the order of the paper's ~70 counts (Fig. 3)
    y = df.beta_counts[df.t_s > 1.0]
    assert 40 < (y.max() - y.min()) / 2 < 120
    assert s["offline"]["identify"]["order"] == 2


@pytest.mark.parametrize("period_loop", [False, True])
def test_compiled_fine_loop_is_bit_identical_to_python_loop(monkeypatch, period_loop):
    """The compiled fine loop, called period by period from Python or from the compiled period
    loop (cosim/period_loop.py, tests/test_period_loop.py), against the Python fine loop."""
    from cosim import fine_loop
    from cosim import period_loop as pl

    sc = _load("paper-fig7")
    sc.duration = 2.0
    calls, run, run_c = [], fine_loop.NativeBlock.run_period, pl.PeriodLoop.run
    monkeypatch.setattr(fine_loop.NativeBlock, "run_period", lambda self, *a, **k: calls.append(1) or run(self, *a, **k))
    monkeypatch.setattr(pl.PeriodLoop, "run", lambda self, *a: calls.append(2) or run_c(self, *a))
    m = Master(sc, native=True)
    m.period_loop = period_loop
    a = m.setup().run().recorder
    assert calls and set(calls) == {2 if period_loop else 1}, "the built-in FMU's run did not take the compiled loop"
    calls.clear()
    b = Master(sc, native=False).setup().run().recorder
    assert not calls
    assert np.array_equal(a.data[: a.n], b.data[: b.n], equal_nan=True)


def test_same_seed_same_numbers():
    sc = _load("paper-fig6")
    sc.duration = 6.0
    sc.noise_counts = 0.5
    a = Master(sc).setup().run().recorder
    b = Master(sc).setup().run().recorder
    assert np.array_equal(a.data[: a.n], b.data[: b.n], equal_nan=True)


def test_identification_verdicts_of_the_paper_scenarios(runs):
    """Issue 19: the estimate's own health beside the tracking verdict. Order-2 RLS at 300 / 600:
    no flag after the switch (the lead around the estimate is stable from the switch on, measured
    0 % of the samples). The paper's order-3 RLS: the lead, which does stabilise the plant, would
    not stabilise its estimate 62 % of the time after the switch (threshold 5 %). MRAC's RLS
    covariance winds up past its prior's trace (8e9 against 4e4). A lead-only run: not estimated."""
    for key in ("fig6", "fig7"):
        idn = runs[key][0]["identification"]
        assert idn["verdict"] == "consistent", idn
        assert idn["criteria"]["lead_unstable_on_estimate_after_switch_fraction"] < 0.05
    o3 = runs["order3"][0]["identification"]
    assert o3["verdict"] == "unstable-design", o3
    assert o3["criteria"]["lead_unstable_on_estimate_after_switch_fraction"] > 0.25
    mrac = runs["mrac"][0]["identification"]
    assert mrac["verdict"] == "diverged" and mrac["criteria"]["trace_P_max"] > 1e3 * mrac["criteria"]["trace_P_limit"]
    fig5 = runs["fig5"][0]
    assert fig5["identification"]["verdict"] == "not-estimated"
    assert fig5["criteria"]["judged_against"] == "envelope and saturation only (lead-only run)"
