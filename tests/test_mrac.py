import math

import numpy as np

from controller import MRACConfig, ModelReferenceAdaptive, design_lead, reduced_arma
from test_adaptive import TS, ref, run_loop


def test_zoh_sampling_zero_is_unstable_so_mrac_refuses():
    J, tau = 1e-4, 0.005
    a, b = reduced_arma(J, tau, TS)
    assert np.abs(np.roots(b)).max() > 1.0  # sampling zero outside the unit circle
    cfg = MRACConfig(n=3, lead=design_lead(J, tau, TS), switch_time=3.0)
    ctrl = ModelReferenceAdaptive(cfg).setup()
    err, u = run_loop(ctrl, a, b, int(8 / TS), ref)
    assert np.all(np.isfinite(u))
    assert ctrl.status["max_zero"] > cfg.zero_radius
    assert ctrl.status["n_fallbacks"] > 0.9 * (5 / TS)
    assert np.abs(err[-200:]).max() < 30.0  # the lead keeps it stable


def test_mrac_cancelling_unstable_zero_diverges_without_guard():
    J, tau = 1e-4, 0.005
    a, b = reduced_arma(J, tau, TS)
    cfg = MRACConfig(n=3, lead=design_lead(J, tau, TS), switch_time=3.0, zero_radius=0.999999,
                     u_limit=1e6)
    ctrl = ModelReferenceAdaptive(cfg).setup()
    ctrl.max_zero = lambda b: 0.0   # disable the guard
    err, u = run_loop(ctrl, a, b, int(5 / TS), ref)
    assert np.abs(u[-20:]).max() > 1e3  # u blows up (hits the widened limit)


def test_mrac_follows_model_with_stable_zeros():
    # plant with a stable zero: y(k+1) = 1.5 y - 0.56 y(k-1) + 0.1 u + 0.05 u(k-1)
    a, b = np.array([-1.5, 0.56]), np.array([0.1, 0.05])
    cfg = MRACConfig(n=2, lead=(0.5, 0.5, 0.0), switch_time=2.0, forgetting=0.99)
    ctrl = ModelReferenceAdaptive(cfg).setup()
    err, u = run_loop(ctrl, a, b, int(10 / TS), lambda t: 10 * math.sin(2 * math.pi * 0.3 * t)
                      + math.sin(2 * math.pi * 7 * t))
    assert np.all(np.isfinite(u))
    assert ctrl.status["n_updates"] > 0.9 * (8 / TS)
    np.testing.assert_allclose(ctrl.theta, np.r_[a, b], rtol=1e-3)
