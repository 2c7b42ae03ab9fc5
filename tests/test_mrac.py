"""MRAC with B = B+ B- (Astrom & Wittenmark, Algorithm 3.1), controller.mrac."""
import math

import numpy as np
import pytest
from scipy.signal import lfilter

from controller import MRACConfig, ModelReferenceAdaptive, design_lead, reduced_arma
from controller.mrac import factor_b, mrac_design, zero_damping
from test_adaptive import TS, ref, run_loop


def test_zero_damping_and_factorisation():
    assert zero_damping(0.5, TS) == pytest.approx(1.0)
    assert zero_damping(-0.5, TS) == pytest.approx(0.2154, abs=1e-4)   # ringing zero
    assert zero_damping(-2.0, TS) < 0 and zero_damping(1.5, TS) < 0    # outside: unstable
    bp, bm, z = factor_b(np.poly([0.6, -0.5, 1.4]) * 0.2)
    np.testing.assert_allclose(bp, [1.0, -0.6])                      # only 0.6 is cancelled
    np.testing.assert_allclose(bm, 0.2 * np.poly([-0.5, 1.4]))
    np.testing.assert_allclose(np.convolve(bp, bm), np.poly([0.6, -0.5, 1.4]) * 0.2)
    # a well-damped complex pair is cancelled as a pair
    zc = 0.5 * np.exp(1j * 0.3)
    bp, bm, _ = factor_b(np.real(np.poly([zc, zc.conjugate()])))
    assert bp.size == 3 and bm.size == 1


@pytest.mark.parametrize("zeros", [[0.5], [-3.7], [0.3, -0.27], [-3.7, 0.2]])
def test_design_places_closed_loop_at_bplus_ao_am(zeros):
    n = len(zeros) + 1
    a = np.poly([0.95, 1.0, 0.6][:n])[1:]
    b = 0.01 * np.poly(zeros)
    cfg = MRACConfig(n=n)
    am = ModelReferenceAdaptive(cfg).setup().am
    d = mrac_design(a, b, am)
    cl = np.polyadd(np.convolve(np.r_[1.0, a], d["R"]), np.convolve(b, d["S"]))
    ao = d["T"] / d["beta"]
    np.testing.assert_allclose(cl, np.convolve(d["Bplus"], np.convolve(ao, am)), atol=1e-10)
    # y = beta B- / Am u_c: unit DC gain, unstable zeros kept, never cancelled
    assert d["beta"] * np.sum(d["Bminus"]) == pytest.approx(np.sum(am))
    assert np.all(np.abs(np.roots(d["Bplus"])) < 1.0) if d["Bplus"].size > 1 else True
    assert d["R"].size == n and d["S"].size == n


def _model_output(ctrl, yd):
    d = ctrl.design
    num = d["beta"] * d["Bminus"]
    num = np.r_[np.zeros(ctrl.am.size - num.size), num]
    return lfilter(num, ctrl.am, yd)


def test_zoh_sampling_zero_is_kept_and_the_loop_follows_the_model():
    J, tau = 1e-4, 0.005
    a, b = reduced_arma(J, tau, TS)
    assert np.abs(np.roots(b)).max() > 1.0  # sampling zero outside the unit circle
    cfg = MRACConfig(n=3, lead=design_lead(J, tau, TS), switch_time=3.0, wn=2 * math.pi * 2.0)
    ctrl = ModelReferenceAdaptive(cfg).setup()
    N = int(10 / TS)
    err, u = run_loop(ctrl, a, b, N, ref)
    assert np.all(np.isfinite(u)) and np.abs(u).max() < cfg.u_limit
    assert ctrl.status["n_fallbacks"] == 0 and ctrl.status["n_updates"] == N - int(3 / TS)
    assert ctrl.status["max_zero"] > 1.0 and ctrl.status["zero_margin"] < 0
    # zeros -2.4 (unstable: kept in B-) and -0.14 (zeta 0.53: well enough damped, cancelled)
    assert ctrl.status["n_cancelled"] == 1
    np.testing.assert_allclose(np.roots(ctrl.design["Bminus"]), [np.roots(b).real.min()], rtol=1e-6)
    yd = np.array([ref(k * TS) for k in range(N)])
    y = err + yd
    ym = _model_output(ctrl, yd)
    tail = slice(N - 300, N)
    # noise-free plant, converged estimate: the loop is the reference model
    assert np.abs(y[tail] - ym[tail]).max() < 1e-3 * np.abs(yd[tail]).max()


def test_cancelling_the_unstable_zero_diverges():
    """The paper's suspected failure: a controller that inverts B (all zeros) blows up."""
    J, tau = 1e-4, 0.005
    a, b = reduced_arma(J, tau, TS)
    cfg = MRACConfig(n=3, lead=design_lead(J, tau, TS), switch_time=3.0, u_limit=1e6)
    ctrl = ModelReferenceAdaptive(cfg).setup()
    ctrl.config.zero_radius, ctrl.config.zeta_min = 1e9, -2.0   # cancel everything
    err, u = run_loop(ctrl, a, b, int(5 / TS), ref)
    assert np.abs(u[-20:]).max() > 1e3


def test_mrac_follows_model_with_stable_zero():
    # plant with a stable, well-damped zero at +0.5: y(k+1) = 1.5 y - 0.56 y(k-1) + 0.1 u - 0.05 u(k-1)
    a, b = np.array([-1.5, 0.56]), np.array([0.1, -0.05])
    cfg = MRACConfig(n=2, lead=(0.5, 0.5, 0.0), switch_time=2.0, forgetting=0.99, u_limit=100.0)
    ctrl = ModelReferenceAdaptive(cfg).setup()
    f = lambda t: 10 * math.sin(2 * math.pi * 0.3 * t) + math.sin(2 * math.pi * 7 * t)  # noqa: E731
    N = int(10 / TS)
    err, u = run_loop(ctrl, a, b, N, f)
    assert np.all(np.isfinite(u))
    np.testing.assert_allclose(ctrl.theta, np.r_[a, b], rtol=1e-3)
    assert ctrl.status["n_cancelled"] == 1 and ctrl.status["n_cancelling"] > 0.9 * (8 / TS)
    yd = np.array([f(k * TS) for k in range(N)])
    ym = _model_output(ctrl, yd)
    assert np.abs((err + yd - ym)[-200:]).max() < 1e-2
