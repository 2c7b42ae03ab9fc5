import numpy as np
import pytest
from scipy.signal import cont2discrete

from models.discretize import ReducedModel, discretize, zoh
from models.linearization import linearize
from models.parameters import ParameterSet


def eq18(J, tau, T):
    """Eq. 18 as derived here: ZOH of 1/(J s^2 (tau s + 1)); the OCR lost the '+' before the last
    term of b2."""
    e = np.exp(-T / tau)
    a = [-2 - e, 1 + 2 * e, -e]
    b = [
        ((1 - e) * tau**2 - T * tau + T**2 / 2) / J,
        (2 * tau**2 * (e - 1) + T * tau * (1 + e) + T**2 * (1 - e) / 2) / J,
        ((1 - e) * tau**2 - T * tau * e - T**2 * e / 2) / J,
    ]
    return np.array(a), np.array(b)


@pytest.fixture(scope="module")
def dis600():
    ps = ParameterSet.paper()
    return discretize(linearize(600, ps), ps.Ts)


def test_zoh_agrees_with_scipy_cont2discrete(dis600):
    lin = linearize(600)
    A, B, C = lin.controller_plant()
    Ad, Bd, *_ = cont2discrete((A, B, C, np.zeros((1, 1))), dis600.Ts, method="zoh")
    assert np.allclose(Ad, dis600.Ad, rtol=1e-10, atol=1e-12)
    assert np.allclose(Bd, dis600.Bd, rtol=1e-10, atol=1e-14 * np.abs(Bd).max())


def test_reduced_model_reproduces_eq18(dis600):
    red = dis600.reduced
    a, b = red.arma()
    a18, b18 = eq18(red.J_hat, red.tau, red.Ts)
    assert np.allclose(a, a18, rtol=1e-10, atol=0)
    assert np.allclose(b, b18, rtol=1e-8, atol=0)


@pytest.mark.parametrize("tau", [0.002, 0.01, 0.05])
def test_eq18_for_other_time_constants(tau):
    red = ReducedModel(J_hat=2e-4, tau=tau, Ts=1 / 91)
    a, b = red.arma()
    a18, b18 = eq18(red.J_hat, tau, red.Ts)
    assert np.allclose(a, a18, rtol=1e-10) and np.allclose(b, b18, rtol=1e-7)


def _freq_response(a, b, w, T):
    z = np.exp(1j * w * T)
    k = np.arange(1, len(a) + 1)
    return np.sum(b * z**-k) / (1 + np.sum(a * z**-k))


def test_full_arma_has_order_of_state_and_matches_reduced_in_the_control_band(dis600):
    assert len(dis600.a) == 6 and len(dis600.b) == 6
    red_a, red_b = dis600.reduced.arma()
    # in the band where the loop is closed (2-10 Hz) the section-5 model is a good approximation;
    # at low frequency gravity stiffness and friction (absent from F = J_hat beta'') take over
    for f in (2.0, 5.0, 10.0):
        w = 2 * np.pi * f
        g_full = _freq_response(dis600.a, dis600.b, w, dis600.Ts)
        g_red = _freq_response(red_a, red_b, w, dis600.Ts)
        assert abs(g_full) / abs(g_red) == pytest.approx(1.0, rel=0.35)


def test_zoh_of_integrator():
    Ad, Bd = zoh(np.array([[0.0]]), np.array([[1.0]]), 0.1)
    assert Ad[0, 0] == 1.0 and Bd[0, 0] == pytest.approx(0.1)
