import numpy as np
import pytest

from models import arm
from models.errors import TrimError
from models.parameters import ParameterSet
from models.plant import build_plant
from models.trim import find_trim


@pytest.mark.parametrize("beta", [100, 300, 600, 1000])
def test_trim_satisfies_force_balance_of_eq1(beta):
    ps = ParameterSet.paper()
    tr = find_trim(beta, ps)
    import casadi as ca

    from models.plant import parameter_symbols

    p, P = parameter_symbols()
    b = ca.SX.sym("b")
    f = ca.Function("f", [b, p], [arm.moment_arm(b, P), arm.gravity_torque(b, P)])
    r, g = (float(v) for v in f(tr.x_si["beta"], ps.vector()))
    # F r(beta) = g(beta): the pneumatic force holds the arm (friction is zero at rest)
    assert tr.outputs["force"] * r == pytest.approx(g, rel=1e-9)
    model = build_plant(ps.options)
    zdot = np.asarray(model.f(tr.z, tr.u, ps.vector())).ravel()  # scaled derivatives
    assert np.max(np.abs(zdot)) < 1e-8
    assert ps["p_atm"] < tr.x_si["p_b"] < ps["p_supply"]
    assert abs(tr.u) < 0.1  # valve near null


def test_beta_outside_stroke_is_refused():
    with pytest.raises(TrimError, match="outside the usable stroke"):
        find_trim(1500)


def test_unholdable_load_is_a_clear_error():
    ps = ParameterSet.paper().with_overrides({"m_arm": 200.0})
    with pytest.raises(TrimError, match="trim at beta"):
        find_trim(200, ps)
