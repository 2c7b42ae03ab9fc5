import numpy as np
import pytest

from models.linearization import linearize
from models.parameters import ParameterSet
from models.plant import build_plant


@pytest.fixture(scope="module")
def lin600():
    return linearize(600)


def test_jacobian_matches_finite_differences(lin600):
    ps = ParameterSet.paper()
    model = build_plant(ps.options)
    x0 = model.to_si(lin600.trim.z)
    u0 = lin600.trim.u
    A_fd = np.zeros_like(lin600.A)
    for j in range(model.nx):
        h = 1e-6 * model.scale[j]
        e = np.zeros(model.nx)
        e[j] = h
        A_fd[:, j] = (model.rhs_si(x0 + e, u0, ps) - model.rhs_si(x0 - e, u0, ps)) / (2 * h)
    du = 1e-6
    B_fd = (model.rhs_si(x0, u0 + du, ps) - model.rhs_si(x0, u0 - du, ps)) / (2 * du)
    scale = np.abs(lin600.A).max(axis=1, keepdims=True) + 1e-12
    assert np.max(np.abs(A_fd - lin600.A) / scale) < 1e-5
    assert np.allclose(B_fd, lin600.B[:, 0], rtol=1e-5, atol=1e-9 * np.abs(lin600.B).max())


def test_output_matrix_picks_beta_and_dp(lin600):
    names = lin600.state_names
    assert lin600.C[0, names.index("beta")] == 1.0
    assert lin600.C[1, names.index("p_a")] == pytest.approx(1.0)
    assert lin600.C[1, names.index("p_b")] == pytest.approx(-1.0)


def test_tau_ratio_near_papers_55_percent():
    t200 = linearize(200).tau
    t600 = linearize(600).tau
    assert 0.50 < t200 / t600 < 0.60
    # eq. 10 from the same model agrees within a few percent
    assert linearize(600).tau_eq10 == pytest.approx(t600, rel=0.05)


def test_tau_maximal_near_midstroke():
    taus = {b: linearize(b).tau for b in (300, 600, 900)}
    assert taus[600] > taus[300] and taus[600] > taus[900]


def test_closed_pressure_loop_has_fast_pressure_pole(lin600):
    poles = lin600.poles_closed_pressure_loop
    assert np.min(poles.real) == pytest.approx(-1 / lin600.tau, rel=0.3)
