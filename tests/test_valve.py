import casadi as ca
import numpy as np
import pytest

from models import valve
from models.parameters import ParameterSet
from models.plant import parameter_symbols


@pytest.fixture(scope="module")
def psi():
    p, P = parameter_symbols()
    r = ca.SX.sym("r")
    f = valve.flow_function(r, P)
    fun = ca.Function("psi", [r, p], [f, ca.jacobian(f, r)])
    pv = ParameterSet.paper().vector()
    return lambda x: tuple(float(v) for v in fun(x, pv))


def test_constants_match_richer_hurmuzlu():
    c1, c2 = valve.flow_constants(287.05, 1.4)
    assert float(c1) == pytest.approx(0.040418, rel=1e-4)
    assert float(c2) == pytest.approx(0.156174, rel=1e-4)
    assert float(valve.critical_ratio(1.4)) == pytest.approx(0.528, abs=5e-4)


def test_choked_region_is_flat(psi):
    assert psi(0.2)[0] == pytest.approx(psi(0.5)[0], rel=1e-14)
    assert psi(0.3)[1] == 0.0


def test_value_and_slope_continuous_at_critical_ratio(psi):
    pcr = float(valve.critical_ratio(1.4))
    lo, hi = psi(pcr - 1e-9), psi(pcr + 1e-9)
    assert hi[0] == pytest.approx(lo[0], rel=1e-8)
    # slope of the subsonic branch at Pcr: zero up to the regularisation (|dpsi/dr| << psi)
    assert abs(hi[1]) < 1e-4 * lo[0]
    assert abs(lo[1]) < 1e-4 * lo[0]


def test_choked_value_equals_c1(psi):
    c1, _ = valve.flow_constants(287.05, 1.4)
    assert psi(0.3)[0] == pytest.approx(float(c1), rel=2e-6)


def test_finite_slope_at_ratio_one_and_zero_flow(psi):
    val, slope = psi(1.0)
    assert val == 0.0
    assert np.isfinite(slope) and slope < 0
    # the slope at 1 is bounded by the laminar-band regularisation, not infinite
    assert abs(slope) < 1e3


def test_matches_unregularised_formula_away_from_one(psi):
    k = 1.4
    _, c2 = valve.flow_constants(287.05, k)
    for r in (0.6, 0.8, 0.95):
        exact = float(c2) * r ** (1 / k) * np.sqrt(1 - r ** ((k - 1) / k))
        assert psi(r)[0] == pytest.approx(exact, rel=1e-4)


def test_reverse_flow_is_antisymmetric():
    p, P = parameter_symbols()
    p1, p2 = ca.SX.sym("p1"), ca.SX.sym("p2")
    q = ca.Function("q", [p1, p2, p], [valve.orifice_flow(p1, p2, 293.15, 293.15, 1e-6, P)])
    pv = ParameterSet.paper().vector()
    assert float(q(5e5, 3e5, pv)) == pytest.approx(-float(q(3e5, 5e5, pv)), rel=1e-14)
    assert float(q(5e5, 3e5, pv)) > 0


def test_port_areas_underlap_at_null():
    p, P = parameter_symbols()
    xi = ca.SX.sym("xi")
    f = ca.Function("a", [xi, p], [ca.vertcat(*valve.port_areas(xi, P))])
    ps = ParameterSet.paper()
    a0 = np.asarray(f(0.0, ps.vector())).ravel()
    assert np.allclose(a0, ps["valve_area_max"] * ps["valve_underlap"])
    a1 = np.asarray(f(1.0, ps.vector())).ravel()
    assert a1[0] > 0 and a1[3] > 0 and a1[1] == 0 and a1[2] == 0



def test_compiled_form_has_the_same_values():
    """flow_function(compiled=True), the form the FMUs' plant_f is generated from
    (tests/test_fmu_compiled_form.py compares the bits there): the plain form's values (to the
    last bits that the product with 1/kappa for /kappa may change) and slopes on both sides of
    Pcr, and the choked value the same for every ratio below it."""
    p, P = parameter_symbols()
    r = ca.SX.sym("r")
    pv = ParameterSet.paper().vector()
    pcr = float(valve.critical_ratio(1.4))
    ratios = (0.0, 0.1, 0.3, pcr * (1 - 1e-12), pcr, pcr * (1 + 1e-12), 0.7, 0.999, 1.0)
    outs = []
    for compiled in (False, True):
        f = valve.flow_function(r, P, compiled=compiled)
        fun = ca.Function("psi", [r, p], [f, ca.jacobian(f, r)])
        outs.append(np.array([[float(v) for v in fun(x, pv)] for x in ratios]))
    np.testing.assert_allclose(outs[1][:, 0], outs[0][:, 0], rtol=1e-15, atol=0.0)
    # the slopes too but at r == Pcr exactly, where max's derivative splits the two branches'
    # (the FMUs' df/dz comes from the plain form: fmu/ccode.py)
    tie = ratios.index(pcr)
    np.testing.assert_allclose(np.delete(outs[1][:, 1], tie), np.delete(outs[0][:, 1], tie), rtol=1e-15, atol=0.0)
    assert outs[1][0, 0] == outs[1][1, 0] == outs[1][2, 0] and outs[1][0, 1] == 0.0
