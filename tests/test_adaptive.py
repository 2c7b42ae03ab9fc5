import math

import numpy as np
import pytest

from controller import AdaptiveConfig, AdaptivePolePlacement, design_lead, reduced_arma

TS = 1 / 91
J, TAU = 1e-4, 0.02


def run_loop(ctrl, a, b, N, ref):
    n = len(a)
    y = [0.0] * n
    u = [0.0] * n
    err, us = [], []
    for k in range(N):
        t = k * TS
        yk = sum(-a[i] * y[-1 - i] + b[i] * u[-1 - i] for i in range(n))
        r = ref(t)
        uk = ctrl.step(t, yk, r)
        y.append(yk)
        u.append(uk)
        err.append(yk - r)
        us.append(uk)
    return np.array(err), np.array(us)


def ref(t):
    # slow sine plus a small faster component for excitation (like the paper's 2 Hz + fast sine)
    return 70 * math.sin(2 * math.pi * 0.5 * t) + 3 * math.sin(2 * math.pi * 5 * t) \
        + 2 * math.sin(2 * math.pi * 11 * t)


def test_adaptive_converges_noise_free():
    a, b = reduced_arma(J, TAU, TS)
    cfg = AdaptiveConfig(n=3, forgetting=0.98, lead=design_lead(J, TAU, TS), switch_time=5.0)
    ctrl = AdaptivePolePlacement(cfg).setup()
    err, u = run_loop(ctrl, a, b, int(15 / TS), ref)
    assert np.all(np.isfinite(u))
    np.testing.assert_allclose(ctrl.theta, np.r_[a, b], rtol=1e-6, atol=1e-8)
    assert ctrl.status["adapting"] and ctrl.status["n_updates"] > 800
    assert ctrl.status["n_fallbacks"] == 0
    # closed-loop polynomial achieved with the true plant
    char = np.convolve(ctrl.l, np.r_[1, a]) + np.convolve(ctrl.p, np.r_[0, b])
    np.testing.assert_allclose(char, ctrl.a_star, atol=1e-6)
    assert np.abs(err[-200:]).max() < 20.0  # 5 Hz and 11 Hz parts lie above the 2 Hz design


def test_adaptive_falls_back_on_common_factor():
    # theta0 with a common factor and no learning before/after (huge dead zone)
    a = np.convolve([1, -0.5], [1, 0.3])[1:]
    b = np.convolve([1, -0.5], [0.1])
    cfg = AdaptiveConfig(n=2, theta0=tuple(np.r_[a, b]), dead_zone=1e9, switch_time=0.0)
    ctrl = AdaptivePolePlacement(cfg).setup()
    a_pl, b_pl = reduced_arma(J, 0.005, TS)
    for k in range(50):
        u = ctrl.step(k * TS, float(k), 0.0)
        assert math.isfinite(u)
    assert ctrl.status["n_fallbacks"] == 50 and ctrl.status["n_updates"] == 0
    np.testing.assert_allclose(ctrl.l, ctrl.lead.l)


def test_adaptive_never_nan_and_config_errors():
    ctrl = AdaptivePolePlacement(AdaptiveConfig(switch_time=0.0)).setup()
    for k in range(100):
        u = ctrl.step(k * TS, 1e12 * (-1) ** k, 0.0)
        assert math.isfinite(u) and abs(u) <= 10.0
    with pytest.raises(ValueError, match="setup"):
        AdaptivePolePlacement().step(0, 0, 0)
    with pytest.raises(ValueError, match="config.n"):
        AdaptivePolePlacement(AdaptiveConfig(n=1)).setup()
    with pytest.raises(ValueError, match="finite"):
        ctrl.step(0.0, float("nan"), 0.0)
