
import casadi as ca
import numpy as np
import pytest

from models import arm
from models.parameters import ParameterSet
from models.plant import parameter_symbols
from models.trim import stroke_range_counts


@pytest.fixture(scope="module")
def geo():
    p, P = parameter_symbols()
    b = ca.SX.sym("b")
    y = arm.cylinder_length(b, P)
    fun = ca.Function("geo", [b, p], [y, ca.jacobian(y, b), arm.moment_arm(b, P), arm.piston_position(b, P)])
    pv = ParameterSet.paper().vector()
    return lambda beta: [float(v) for v in fun(beta, pv)]


def test_moment_arm_is_minus_dy_dbeta(geo):
    for beta in np.linspace(0.0, 1.8, 7):
        _, dy, r, _ = geo(beta)
        assert r == pytest.approx(-dy, rel=1e-12)


def test_papers_special_case_r0_equals_l2():
    # "if beta = 0 and l2 = l5, then g(0) = m g l1 and r(0) = l2" (section 2.1)
    p, P = parameter_symbols()
    ps = ParameterSet.paper().with_overrides({"l2": 0.05, "l5": 0.05})
    b = ca.SX.sym("b")
    f = ca.Function("f", [b, p], [arm.moment_arm(b, P), arm.gravity_torque(b, P)])
    r0, g0 = (float(v) for v in f(0.0, ps.vector()))
    assert r0 == pytest.approx(0.05, rel=1e-12)
    assert g0 == pytest.approx(ps["m_arm"] * ps["g"] * ps["l1"], rel=1e-12)


def test_midstroke_at_600_counts_and_stroke_spans_about_0_to_1200(geo):
    ps = ParameterSet.paper()
    assert geo(600 * ps.rad_per_count)[3] == pytest.approx(ps["stroke"] / 2, abs=1e-12)
    lo, hi = stroke_range_counts(ps)
    assert -100 < lo < 50 and 1100 < hi < 1250
    # moment arm stays positive (no over-centre) over the whole stroke
    for c in np.linspace(lo, hi, 20):
        assert geo(c * ps.rad_per_count)[2] > 0.02
