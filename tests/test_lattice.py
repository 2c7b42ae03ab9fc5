import numpy as np
import pytest

from controller import LatticeFilter


def batch_J(u, y, m, lam):
    N = len(y)
    w = np.sqrt(lam ** (N - 1 - np.arange(N)))
    if m == 0:
        return np.sum((w * y) ** 2)
    X = np.zeros((N, 2 * m))
    for i in range(1, m + 1):   # pre-windowed lags (eq. 14 regressor)
        X[i:, i - 1] = -y[:-i]
        X[i:, m + i - 1] = u[:-i]
    th, *_ = np.linalg.lstsq(X * w[:, None], y * w, rcond=None)
    return np.sum((w * (y - X @ th)) ** 2)


@pytest.mark.parametrize("lam", [1.0, 0.97])
def test_lattice_equals_batch_for_every_order_and_time(lam):
    rng = np.random.default_rng(7)
    N = 120
    u = rng.standard_normal(N)
    y = np.zeros(N)
    for k in range(3, N):
        y[k] = 1.6 * y[k - 1] - 0.8 * y[k - 2] + 0.1 * y[k - 3] + u[k - 1] + 0.4 * u[k - 2] \
            + 0.05 * rng.standard_normal()
    nmax = 5
    lf = LatticeFilter(nmax, lam)
    for k in range(N):
        J = lf.update(u[k], y[k])
        if k >= 2 * nmax + 2 and k % 7 == 0 or k == N - 1:
            ref = [batch_J(u[:k + 1], y[:k + 1], m, lam) for m in range(nmax + 1)]
            np.testing.assert_allclose(J, ref, rtol=1e-8)
    assert np.all(np.diff(J) <= 1e-12 * J[0])   # J_N non-increasing with order
    th2 = lf.theta(2)
    assert th2.shape == (4,)


def test_lattice_errors():
    with pytest.raises(ValueError, match="forgetting"):
        LatticeFilter(3, 0.0)
    with pytest.raises(ValueError, match="finite"):
        LatticeFilter(3).update(float("nan"), 0.0)
