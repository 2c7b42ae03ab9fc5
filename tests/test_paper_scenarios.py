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
                              ("fig7_nogravity", "paper-fig7", {"m_arm": 0.0}),
                              ("order3", "paper-order3", {}), ("mrac", "paper-mrac", {}),
                              ("fig5", "paper-fig5", {})]:
        d = base / key
        out[key] = (run_scenario(_load(name, **params), d), d)
    return out


@pytest.mark.parametrize("key", ["fig6", "fig7"])
def test_order2_adaptive_is_stable_at_300_and_600(runs, key):
    s, _ = runs[key]
    assert s["status"] == "ok" and s["stable"]
    assert s["controller_status"]["n_fallbacks"] == 0
    # tracking after adaptation no worse than with the lead (measured ~18-24 vs ~30 counts)
    assert s["rms_error_after_counts"] < 1.1 * s["rms_error_before_counts"]
    assert s["rms_error_after_counts"] < 40.0


def test_steady_offset_is_from_gravity(runs):
    with_g = runs["fig7"][0]["steady_offset_counts"]
    without = runs["fig7_nogravity"][0]["steady_offset_counts"]
    assert with_g < -3.0             # the arm sags below the reference (gravity pulls beta down)
    assert abs(with_g) > 3 * abs(without)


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


def test_mrac_is_worse_than_pole_placement(runs):
    pp, mrac = runs["fig7"][0], runs["mrac"][0]
    assert mrac["rms_error_after_counts"] > 1.5 * pp["rms_error_after_counts"]


def test_fig5_lattice_orders(runs):
    s, d = runs["fig5"]
    for J in (s["offline"]["lattice_J"], s["variants"]["200"]["lattice_J"]):
        J = {int(k): v for k, v in J.items()}
        assert J[2] < 0.5 * J[1]          # order 2 fits much better than order 1
        assert J[4] > 0.95 * J[3]         # little is gained from 3 to 4
        assert all(J[m + 1] <= J[m] * (1 + 1e-9) for m in range(1, 6))  # nested least squares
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


def test_compiled_fine_loop_is_bit_identical_to_python_loop():
    sc = _load("paper-fig7")
    sc.duration = 2.0
    a = Master(sc, native=True).setup().run().recorder
    b = Master(sc, native=False).setup().run().recorder
    assert np.array_equal(a.data[: a.n], b.data[: b.n], equal_nan=True)


def test_same_seed_same_numbers():
    sc = _load("paper-fig6")
    sc.duration = 6.0
    sc.noise_counts = 0.5
    a = Master(sc).setup().run().recorder
    b = Master(sc).setup().run().recorder
    assert np.array_equal(a.data[: a.n], b.data[: b.n], equal_nan=True)
