import numpy as np
import pytest
from scipy.signal import cont2discrete

from controller import ArmaRegressor, arma_simulate, reduced_arma


@pytest.mark.parametrize("J,tau", [(1e-4, 0.005), (1e-4, 0.02), (3e-3, 0.03), (1.0, 0.011)])
def test_reduced_arma_matches_zoh(J, tau):
    Ts = 1 / 91
    a, b = reduced_arma(J, tau, Ts)
    num, den, _ = cont2discrete(([1.0], [J * tau, J, 0.0, 0.0]), Ts, method="zoh")
    num = np.ravel(num)
    num = num / den[0]
    den = den / den[0]
    np.testing.assert_allclose(a, den[1:], rtol=1e-12)
    # num = [~0, b1, b2, b3] (no direct feed-through)
    assert abs(num[0]) < 1e-12 * np.abs(num).max()
    np.testing.assert_allclose(b, num[1:], rtol=1e-10)
    # b2 with the derived '+' before its last term (lost in the paper's OCR text)
    E = np.exp(-Ts / tau)
    b2 = (2 * tau ** 2 * (E - 1) + Ts * tau * (1 + E) + Ts ** 2 * (1 - E) / 2) / J
    assert b[1] == pytest.approx(b2, rel=1e-12)


def test_reduced_arma_bad_args():
    with pytest.raises(ValueError, match="tau"):
        reduced_arma(1e-4, 0.0, 0.01)


def test_regressor_and_simulate_agree():
    a, b = reduced_arma(1e-4, 0.02, 1 / 91)
    rng = np.random.default_rng(3)
    u = rng.standard_normal(50)
    y = arma_simulate(a, b, u)
    reg = ArmaRegressor(3)
    theta = np.concatenate((a, b))
    for k in range(49):
        reg.push(y[k], u[k])
        assert reg.phi[0] == -y[k] and reg.phi[3] == u[k]
        assert theta @ reg.phi == pytest.approx(y[k + 1], abs=1e-9)
    assert y[0] == 0.0
