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


def _section5_lead_loop(est, J, tau, resolution=1, seconds=20.0, N=None, offset=0.3):
    """Exact section-5 plant with the lead, encoder 4000*resolution counts/rev (truncation)."""
    from studies.estimator_study import StudyCase, run_case  # noqa: F401 (same loop as the study)
    from controller.lead import design_lead
    from models.discretize import ReducedModel, zoh
    rm = ReducedModel(J, tau, TS)
    Ad, Bd = zoh(*rm.state_space()[:2], TS)
    lead = design_lead(J, tau, TS)
    reg = ArmaRegressor(3)
    z = [0.0] * getattr(est, "reference_lags", 0)
    x = np.zeros(3)
    for k in range(N if N is not None else int(seconds / TS)):
        t = k * TS
        yd = 600.0 + 70.0 * math.sin(2 * math.pi * t)
        ym = math.floor((600.0 + offset + x[0]) * resolution) / resolution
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


# --------------------------------------------------------------------------- issue 19
@pytest.mark.parametrize("name", ["pem", "pem-damped"])
def test_pem_identifies_section5_through_the_1_count_encoder_in_the_lead_loop(name):
    """The prediction-error estimators (controller/pem.py) on the exact eq. 18 plant in the lead
    loop, 1-count truncating encoder, 40 s at forgetting 0.999: tau and J_hat within 5 % (the
    structured bias-compensated LS is off by > 5 % here, issue 19). Three start offsets (the
    loop is chaotic at the count level), each must pass; measured errors: tau -0.4 %, J_hat -0.01 %."""
    from controller.pem import damped_arma

    J, tau = 1.6e-4, 0.0143
    for off in (0.1, 0.45, 0.8):
        est = make_estimator(name, 3, TS, forgetting=0.999)
        _section5_lead_loop(est, J, tau, N=int(40 / TS), offset=off)
        assert est.tau == pytest.approx(tau, rel=0.05)
        assert est.J_hat == pytest.approx(J, rel=0.05)
        assert abs(est.damping_rate) < 1.0            # section 5's model: no damping
        assert not est.at_bound and est.trace < est.trace_limit
        a, b = damped_arma(est.J_hat, est.tau, est.damping_rate, TS)
        np.testing.assert_allclose(est.theta, np.r_[a, b], rtol=1e-12)


def test_damped_arma_is_the_zoh_and_eq18_without_damping():
    """damped_arma against scipy's ZOH of 1 / (J s (s + a) (tau s + 1)) (an independent
    discretisation), and equal to eq. 18 for a = 0."""
    from scipy.signal import cont2discrete

    from controller.pem import damped_arma

    for J, tau, a in ((1.6e-4, 0.0143, 8.8), (2e-4, 0.05, -0.5), (1e-4, 0.0011, 30.0), (1.6e-4, 0.1, 10.0)):
        num, den, _ = cont2discrete(([1.0 / J], np.polymul([1.0, a, 0.0], [tau, 1.0])), TS, "zoh")
        num, den = np.ravel(num) / den[0], np.ravel(den) / den[0]
        ad, bd = damped_arma(J, tau, a, TS)
        np.testing.assert_allclose(ad, den[1:], rtol=1e-9)
        np.testing.assert_allclose(bd, num[-3:], rtol=1e-6)
    a3, b3 = reduced_arma(1.6e-4, 0.0143, TS)
    ad, bd = damped_arma(1.6e-4, 0.0143, 0.0, TS)
    np.testing.assert_array_equal(ad, a3)
    np.testing.assert_allclose(damped_arma(1.6e-4, 0.0143, 1e-7, TS)[1], b3, rtol=1e-6)


def test_pem_reports_an_estimate_at_its_search_bound():
    """A search range that excludes the true tau (14.3 ms): the estimate ends on the bound and
    says so; the structured estimator does the same with its golden-section bound."""
    J, tau = 1.6e-4, 0.0143
    est = make_estimator("pem", 3, TS, forgetting=0.999, tau_bounds=(0.1 * TS, 0.5 * TS))
    _section5_lead_loop(est, J, tau, N=int(20 / TS))
    assert est.at_bound and est.tau == pytest.approx(0.5 * TS, rel=0.01)
    st = StructuredEstimator(3, TS, method="ls", tau_bounds=(0.1 * TS, 0.5 * TS))
    _section5_lead_loop(st, J, tau, N=int(10 / TS), resolution=1000)
    assert st.at_bound
    assert not RLS(3).at_bound and RLS(3, P0=10.0).trace == RLS(3, P0=10.0).trace_limit == 60.0


def test_pem_bad_settings_are_one_line_errors():
    with pytest.raises(ValueError, match="third order"):
        make_estimator("pem", 2, TS)
    with pytest.raises(ValueError, match="f_c"):
        make_estimator("pem", 3, TS, f_c=100.0)
    with pytest.raises(ValueError, match="tau_bounds"):
        make_estimator("pem", 3, TS, tau_bounds=(0.02, 0.01))


def test_frozen_time_closed_loop_radius():
    """A L + B P: equal to A* for the pole-placement design (radius = the design's), and the
    fixed lead against a model it destabilises (a gain 20x the plant's) is flagged."""
    from controller.diophantine import DiophantineSolver, desired_polynomial
    from controller.health import closed_loop_polynomial, closed_loop_radius
    from controller.lead import design_lead

    a, b = reduced_arma(1.6e-4, 0.0143, TS)
    a_star = desired_polynomial(3, TS, 12.566, 0.7)
    l, p, _ = DiophantineSolver(3).solve_coefficients(np.r_[a, b].tolist(), a_star)
    np.testing.assert_allclose(closed_loop_polynomial(np.r_[a, b], l, p), a_star, atol=1e-9)
    assert closed_loop_radius(np.r_[a, b], l, p) == pytest.approx(max(abs(np.roots(a_star))), rel=1e-6)
    lead = design_lead(1.6e-4, 0.0143, TS)
    assert closed_loop_radius(np.r_[a, b], lead.l, lead.p) < 1.0
    assert closed_loop_radius(np.r_[a, 20 * b], lead.l, lead.p) > 1.0
    assert math.isnan(closed_loop_radius([math.nan] * 6, lead.l, lead.p))
