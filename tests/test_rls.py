import numpy as np
import pytest

from controller import RLS, ArmaRegressor, identify
from _ctrl_helpers import closed_loop_lead

J, TAU = 1e-4, 0.02


def test_rls_recovers_eq18_exactly():
    u, y, a, b = closed_loop_lead(J, TAU, 1500, seed=0, truncate=False, dither=0.5)
    theta_true = np.concatenate((a, b))
    rls = RLS(3, forgetting=0.98, P0=1e4)
    reg = ArmaRegressor(3)
    for k in range(len(u)):
        if k:
            rls.update(reg.phi, y[k])
        reg.push(y[k], u[k])
    np.testing.assert_allclose(rls.theta, theta_true, rtol=1e-8, atol=1e-10)
    assert abs(rls.prediction_error) < 1e-6
    np.testing.assert_allclose(rls.P, rls.P.T, atol=0)


def wander_a(h, n):
    """Wandering statistic: ||std(a) over the last half|| / ||mean(a) over the last half||."""
    tail = h[h.shape[0] // 2:, :n]
    return np.linalg.norm(tail.std(0)) / np.linalg.norm(tail.mean(0))


def test_truncation_makes_high_orders_wander():
    # Paper section 5: with whole-count output, orders 4 and 3 do not converge, order 2 does.
    for seed in range(3):
        u, y, _, _ = closed_loop_lead(J, TAU, 3000, seed=seed, truncate=True)
        w = {n: wander_a(identify(u, y, n, forgetting=0.99, P0=1e4).theta_history, n)
             for n in (2, 3, 4)}
        # Band (seeds 0..5 gave W2 = 0.0008..0.0012, W3 = 0.029..0.089, W4 = 0.034..0.091):
        assert w[2] < 0.005, w
        assert w[3] > 0.015 and w[4] > 0.015, w
        assert min(w[3], w[4]) > 10 * w[2], w


def test_dead_zone_skips_and_cov_bound():
    rls = RLS(2, forgetting=0.9, P0=1.0, dead_zone=0.5, cov_max=10.0)
    phi = np.array([0.0, 0.0, 1.0, 0.0])
    rls.update(phi, 0.1)
    assert rls.n_skipped == 1 and rls.n_updates == 0
    for _ in range(100):
        rls.update(np.zeros(4), 1.0)
    assert rls.trace <= 10.0 + 1e-9


def test_rls_bad_args():
    with pytest.raises(ValueError, match="forgetting"):
        RLS(2, forgetting=1.5)
    with pytest.raises(ValueError, match="P0"):
        RLS(2, P0=0)
    with pytest.raises(ValueError, match="theta0"):
        RLS(2, theta0=[1, 2])
