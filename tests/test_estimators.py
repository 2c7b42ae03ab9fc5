"""Quantisation-robust estimators (issue 12): BCLS, closed-loop IV, structured section-5 model."""
import math

import numpy as np
import pytest

from controller.adaptive import AdaptiveConfig, AdaptivePolePlacement
from controller.arma import ArmaRegressor, reduced_arma
from controller.bcls import BCLS
from controller.estimators import ESTIMATORS, ROBUST, make_estimator
from controller.ivls import RecursiveIV
from controller.rls import RLS
from controller.structured import StructuredEstimator

TS = 1.0 / 91.0
A_TRUE = np.array([-1.5, 0.7])
B_TRUE = np.array([1.0, 0.5])


def _arx_open_loop(N=20000, seed=1):
    """Stable 2nd-order plant, white input, output read with a truncation-like error uniform on
    [0, 1) (mean 1/2, variance 1/12): the open-loop errors-in-variables set-up of BCLS."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(N)
    y = np.zeros(N)
    for k in range(2, N):
        y[k] = -A_TRUE @ y[k - 2:k][::-1] + B_TRUE @ u[k - 2:k][::-1]
    ym = y + rng.uniform(0.0, 1.0, N)
    return u, ym


def _run(est, u, ym, n=2):
    reg = ArmaRegressor(n)
    for k in range(len(u)):
        if k > 0:
            est.update(reg.phi, ym[k])
        reg.push(ym[k], u[k])
    return est.theta.copy()


def test_bcls_removes_the_bias_least_squares_has_in_open_loop():
    u, ym = _arx_open_loop()
    th_ls = _run(RLS(2, forgetting=1.0), u, ym)
    th_bc = _run(BCLS(2, forgetting=1.0), u, ym)
    true = np.r_[A_TRUE, B_TRUE]
    err_ls = np.max(np.abs(th_ls - true))
    err_bc = np.max(np.abs(th_bc - true))
    assert err_ls > 0.02            # LS is biased by the output noise
    assert err_bc < 0.01            # BCLS is consistent
    assert err_bc < err_ls / 3


def test_closed_loop_iv_is_consistent_where_least_squares_is_not():
    rng = np.random.default_rng(3)
    N = 30000
    r = 5.0 * rng.standard_normal(N)            # a rich reference
    w = rng.uniform(-1.0, 1.0, N)               # measurement error, variance 1/3
    y = np.zeros(N)
    ym = np.zeros(N)
    u = np.zeros(N)
    rls, iv = RLS(2, forgetting=1.0), RecursiveIV(2, forgetting=1.0, cov_max=None)
    reg = ArmaRegressor(2)
    z = [0.0] * iv.reference_lags
    for k in range(N):
        if k >= 2:
            y[k] = -A_TRUE @ y[k - 2:k][::-1] + B_TRUE @ u[k - 2:k][::-1]
        ym[k] = y[k] + w[k]
        if k > 0:
            rls.update(reg.phi, ym[k])
            iv.update(reg.phi, ym[k], z)
        u[k] = 0.3 * (r[k] - ym[k])             # feedback: u is correlated with the noise
        reg.push(ym[k], u[k])
        z.insert(0, r[k])
        z.pop()
    true = np.r_[A_TRUE, B_TRUE]
    err_ls = np.max(np.abs(rls.theta - true))
    err_iv = np.max(np.abs(iv.theta - true))
    assert err_ls > 0.05
    assert err_iv < 0.03
    assert err_iv < err_ls / 2


def _section5_lead_loop(est, J, tau, resolution, seconds=20.0):
    """Exact section-5 plant with the lead, encoder 4000*resolution counts/rev (truncation)."""
    from cosim.estimator_study import StudyCase, run_case  # noqa: F401 (same loop as the study)
    from controller.lead import design_lead
    from models.discretize import ReducedModel, zoh
    rm = ReducedModel(J, tau, TS)
    Ad, Bd = zoh(*rm.state_space()[:2], TS)
    lead = design_lead(J, tau, TS)
    reg = ArmaRegressor(3)
    z = [0.0] * getattr(est, "reference_lags", 0)
    x = np.zeros(3)
    for k in range(int(seconds / TS)):
        t = k * TS
        yd = 600.0 + 70.0 * math.sin(2 * math.pi * t)
        ym = math.floor((600.3 + x[0]) * resolution) / resolution
        if k > 0:
            est.update(reg.phi, ym, z) if z else est.update(reg.phi, ym)
        u = lead.step(ym - yd)
        reg.push(ym, u)
        if z:
            z.insert(0, yd)
            z.pop()
        x = Ad @ x + Bd[:, 0] * u
    return est


@pytest.mark.parametrize("method", ["ls", "bcls", "iv"])
def test_structured_estimator_recovers_J_hat_and_tau_with_a_fine_encoder(method):
    J, tau = 1.6e-4, 0.0143
    est = StructuredEstimator(3, TS, method=method, noise_var=1.0 / 12e6)
    _section5_lead_loop(est, J, tau, resolution=1000)
    assert est.tau == pytest.approx(tau, rel=0.01)
    assert est.J_hat == pytest.approx(J, rel=0.01)
    a, b = reduced_arma(est.J_hat, est.tau, TS)
    np.testing.assert_allclose(est.theta, np.r_[a, b], rtol=1e-12)
    assert est.trace > 0 and est.P.shape == (2, 2)


def test_structured_theta_is_eq18():
    est = StructuredEstimator(3, TS)
    p = math.exp(-TS / 0.02)
    a, b = reduced_arma(1.0 / 5000.0, 0.02, TS)
    np.testing.assert_allclose(est.model(p, 5000.0), np.r_[a, b], rtol=1e-12)


def test_registry_and_bad_names():
    assert "robust" in ESTIMATORS and ROBUST in ESTIMATORS
    for name in ESTIMATORS:
        est = make_estimator(name, 3, TS)
        assert est.theta.shape == (6,)
        assert hasattr(est, "prediction_error") and math.isfinite(est.trace)
    with pytest.raises(ValueError, match="unknown estimator"):
        make_estimator("magic", 3, TS)
    with pytest.raises(ValueError, match="third order"):
        make_estimator("structured", 2, TS)


def test_rls_is_the_default_and_identical_to_naming_it():
    def run(cfg):
        ctrl = AdaptivePolePlacement(cfg).setup()
        out = []
        y = 0.0
        for k in range(300):
            t = k * TS
            u = ctrl.step(t, math.floor(y), 600 + 70 * math.sin(2 * math.pi * t) - 600)
            y += 3.0 * u + 0.01 * k
            out.append(u)
        return out, ctrl
    out0, c0 = run(AdaptiveConfig(n=3, switch_time=1.0))
    out1, c1 = run(AdaptiveConfig(n=3, switch_time=1.0, estimator="rls"))
    assert type(c0.rls) is RLS
    assert out0 == out1


def test_adaptive_controller_passes_the_reference_to_iv_estimators():
    ctrl = AdaptivePolePlacement(AdaptiveConfig(n=3, estimator="structured-iv")).setup()
    assert len(ctrl._zref) == ctrl.rls.reference_lags
    for k in range(5):
        ctrl.step(k * TS, 0.0, float(k))
    assert ctrl._zref[:4] == [4.0, 3.0, 2.0, 1.0]
