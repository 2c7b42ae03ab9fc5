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


def _arx_data(N=120, seed=7, su=1.0, sy=1.0):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(N)
    y = np.zeros(N)
    for k in range(3, N):
        y[k] = 1.6 * y[k - 1] - 0.8 * y[k - 2] + 0.1 * y[k - 3] + u[k - 1] + 0.4 * u[k - 2] \
            + 0.05 * rng.standard_normal()
    return su * u, sy * y


def _batch_theta(u, y, m, lam):
    N = len(y)
    w = np.sqrt(lam ** (N - 1 - np.arange(N)))
    X = np.zeros((N, 2 * m))
    for i in range(1, m + 1):
        X[i:, i - 1] = -y[:-i]
        X[i:, m + i - 1] = u[:-i]
    Xw = X * w[:, None]
    cn = np.linalg.norm(Xw, axis=0)
    th, *_ = np.linalg.lstsq(Xw / cn, y * w, rcond=None)
    return th / cn


@pytest.mark.parametrize("lam", [1.0, 0.97])
def test_theta_from_reflection_coefficients_equals_batch(lam):
    u, y = _arx_data()
    nmax = 5
    lf = LatticeFilter(nmax, lam)
    for k in range(len(y)):
        lf.update(u[k], y[k])
        if k in (20, 57, len(y) - 1):
            for m in range(1, nmax + 1):
                ref = _batch_theta(u[:k + 1], y[:k + 1], m, lam)
                np.testing.assert_allclose(lf.theta(m), ref, rtol=0, atol=1e-7 * np.abs(ref).max())
    th3 = lf.theta(3)     # true system (order 3) recovered
    np.testing.assert_allclose(th3, [-1.6, 0.8, -0.1, 1.0, 0.4, 0.0], atol=0.05)


def test_units_do_not_matter():
    """Counts and volts: rescaling a channel rescales J (y only) and b, to round-off."""
    u, y = _arx_data()
    a, b = LatticeFilter(4, 0.98), LatticeFilter(4, 0.98)
    for k in range(len(y)):
        Ja = a.update(u[k], y[k])
        Jb = b.update(1e-3 * u[k], 1e3 * y[k])
    np.testing.assert_allclose(Jb, 1e6 * Ja, rtol=1e-9)
    ta, tb = a.theta(2), b.theta(2)
    np.testing.assert_allclose(tb, np.r_[ta[:2], 1e6 * ta[2:]], rtol=1e-9)


def test_lattice_structure_is_per_stage_2x2():
    """O(n_max) per sample: n_max stages of 2 x 2 reflection coefficients and energies."""
    u, y = _arx_data(N=60)
    lf = LatticeFilter(4, 0.99)
    for k in range(len(y)):
        lf.update(u[k], y[k])
    assert lf.forward_reflection.shape == lf.backward_reflection.shape == (4, 2, 2)
    assert lf.forward_energy.shape == (5, 2, 2) and lf.backward_energy.shape == (4, 2, 2)
    g = lf.conversion_factor
    assert g.shape == (5,) and np.all((g > 0) & (g <= 1)) and np.all(np.diff(g) <= 0)
    # J_m is the (1, 1) element of the forward error energy of stage m (y channel), in y units
    np.testing.assert_allclose(lf.J, lf.forward_energy[:, 0, 0] * lf._scale[0] ** 2)


def test_prewindowing_leading_zeros_and_reset():
    u, y = _arx_data()
    u0, y0 = np.r_[np.zeros(30), u], np.r_[np.zeros(30), y]
    a, b = LatticeFilter(3), LatticeFilter(3)
    for k in range(len(y0)):
        Jb = b.update(u0[k], y0[k])
        if k < 30:
            assert np.all(Jb == 0.0)
    for k in range(len(y)):
        Ja = a.update(u[k], y[k])
    np.testing.assert_allclose(Jb, Ja, rtol=1e-12)
    b.reset()
    assert np.all(b.J == 0.0) and b.n_samples == 0
    for k in range(len(y)):
        Jb = b.update(u[k], y[k])
    np.testing.assert_allclose(Jb, Ja, rtol=1e-12)
    with pytest.raises(ValueError, match="exciting"):
        LatticeFilter(2).theta(1)


# ---- covariance window (issue 11): J_N over k = n_max .. N-1 for every order --------------------
from controller import CovarianceLattice, identify  # noqa: E402


def batch_J_cov(u, y, m, nmax, lam):
    """Weighted LS cost over k = nmax .. N-1 (same window for every order m), measured lags only."""
    N = len(y)
    ks = np.arange(nmax, N)
    w = np.sqrt(lam ** (N - 1 - ks))
    yy = y[ks]
    if m == 0:
        return np.sum((w * yy) ** 2), np.zeros(0)
    X = np.column_stack([-y[ks - i] for i in range(1, m + 1)] + [u[ks - i] for i in range(1, m + 1)])
    th, *_ = np.linalg.lstsq(X * w[:, None], yy * w, rcond=None)
    return np.sum((w * (yy - X @ th)) ** 2), th


@pytest.mark.parametrize("lam", [1.0, 0.97])
@pytest.mark.parametrize("offset", [0.0, 600.0])
def test_covariance_lattice_equals_batch_on_the_same_window(lam, offset):
    u, y = _arx_data(N=150, seed=3)
    y = y + offset            # an offset the model has no constant for: still exact LS
    nmax = 6
    lf = CovarianceLattice(nmax, lam)
    for k in range(len(y)):
        J = lf.update(u[k], y[k])
        if k < nmax:
            assert np.all(J == 0.0) and lf.n_equations == 0
        if k >= 4 * nmax and (k % 11 == 0 or k == len(y) - 1):
            for m in range(nmax + 1):
                ref, th = batch_J_cov(u[:k + 1], y[:k + 1], m, nmax, lam)
                assert abs(J[m] - ref) <= 1e-9 * ref, (k, m, J[m], ref)
                if m:
                    np.testing.assert_allclose(lf.theta(m), th, rtol=0, atol=1e-8 * np.abs(th).max())
    assert np.all(np.diff(J) <= 1e-12 * J[0])


def test_covariance_window_differs_from_prewindowed_and_ignores_the_start():
    """The pre-windowed J_N charges the jump from the assumed zeros; the covariance J_N does not."""
    u, y = _arx_data(N=150, seed=4)
    y = y + 600.0
    cov, pre = CovarianceLattice(4), LatticeFilter(4)
    for k in range(len(y)):
        Jc = cov.update(u[k], y[k])
        Jp = pre.update(u[k], y[k])
    assert Jp[3] > 10 * Jc[3]          # pre-windowed order 3 is dominated by the first samples
    # changing the first n_max samples changes the regressors only: J_0 is unaffected
    y2 = y.copy()
    y2[:4] += 1e3
    c2 = CovarianceLattice(4)
    for k in range(len(y)):
        J2 = c2.update(u[k], y2[k])
    assert J2[0] == pytest.approx(Jc[0], rel=1e-12)


def test_covariance_lattice_units_and_errors():
    u, y = _arx_data()
    a, b = CovarianceLattice(4, 0.98), CovarianceLattice(4, 0.98)
    for k in range(len(y)):
        Ja = a.update(u[k], y[k])
        Jb = b.update(1e-3 * u[k], 1e3 * y[k])
    np.testing.assert_allclose(Jb, 1e6 * Ja, rtol=1e-9)
    with pytest.raises(ValueError, match="exciting"):
        CovarianceLattice(2).theta(1)
    with pytest.raises(ValueError, match="forgetting"):
        CovarianceLattice(2, 1.5)
    with pytest.raises(ValueError, match="finite"):
        CovarianceLattice(2).update(0.0, float("inf"))
    a.reset()
    assert a.n_samples == 0 and np.all(a.J == 0.0)


def test_identify_lattice_window_default_is_covariance():
    u, y = _arx_data(N=200, seed=5)
    res = identify(u, y, 2, lattice_nmax=5)
    assert res.lattice_window == "covariance"
    for m in range(1, 6):
        ref, _ = batch_J_cov(u, y, m, 5, 1.0)
        assert res.lattice_J[m] == pytest.approx(ref, rel=1e-9)
    pre = identify(u, y, 2, lattice_nmax=5, window="prewindowed")
    assert pre.lattice_window == "prewindowed"
    assert pre.lattice_J[2] == pytest.approx(batch_J(u, y, 2, 1.0), rel=1e-8)
    with pytest.raises(ValueError, match="window"):
        identify(u, y, 2, lattice_nmax=5, window="sliding")
