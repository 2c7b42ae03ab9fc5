"""Chamber thermodynamics: closed valve, adiabatic: p V^k constant and mass conserved."""
import numpy as np
import pytest

from models.parameters import ParameterSet
from models.plant import build_plant
from models.simulate import simulate


@pytest.fixture(scope="module")
def closed_adiabatic():
    ps = ParameterSet.paper().with_overrides(
        {"valve_underlap": 0.0, "valve_leak_area": 0.0}, thermo="adiabatic")
    model = build_plant(ps.options)
    # start at midstroke with unbalanced pressures and a rate: the piston oscillates on the air springs
    x0 = np.array([600 * ps.rad_per_count, 0.8, 4.0e5, 3.0e5, 293.15, 293.15])
    t = np.linspace(0.0, 0.5, 501)
    res = simulate(t, np.zeros(500), model.to_scaled(x0), ps, model)
    return ps, res


def _volumes(ps, res):
    Va = ps["A_a"] * (res["x_piston"] + ps["x_dead_a"])
    Vb = ps["A_b"] * (ps["stroke"] - res["x_piston"] + ps["x_dead_b"])
    return Va, Vb


def test_piston_really_moves(closed_adiabatic):
    ps, res = closed_adiabatic
    assert np.ptp(res["x_piston"]) > 0.005


def test_p_v_kappa_constant(closed_adiabatic):
    ps, res = closed_adiabatic
    Va, Vb = _volumes(ps, res)
    k = ps["kappa"]
    for p, V in ((res["p_a"], Va), (res["p_b"], Vb)):
        inv = p * V**k
        assert np.ptp(inv) / inv[0] < 1e-7


def test_mass_conserved(closed_adiabatic):
    ps, res = closed_adiabatic
    Va, Vb = _volumes(ps, res)
    R = ps["R_gas"]
    for p, V, T in ((res["p_a"], Va, res["T_a"]), (res["p_b"], Vb, res["T_b"])):
        m = p * V / (R * T)
        assert np.ptp(m) / m[0] < 1e-7


def test_heat_transfer_pulls_temperature_to_wall():
    ps = ParameterSet.paper().with_overrides({"valve_underlap": 0.0, "h_wall": 200.0})
    model = build_plant(ps.options)
    x0 = np.array([600 * ps.rad_per_count, 0.0, 4.0e5, 4.0e5, 330.0, 330.0])
    t = np.linspace(0.0, 2.0, 201)
    res = simulate(t, np.zeros(200), model.to_scaled(x0), ps, model)
    # starts 37 K above the wall and ends within 3 K of it
    assert abs(res["T_a"][-1] - ps["T_wall"]) < 3.0
    assert abs(res["T_a"][20] - ps["T_wall"]) < abs(res["T_a"][0] - ps["T_wall"])


@pytest.mark.parametrize("mode", ["isothermal", "polytropic"])
def test_simple_modes_have_four_states_and_run(mode):
    ps = ParameterSet.paper().with_overrides(thermo=mode)
    model = build_plant(ps.options)
    assert model.state_names == ["beta", "omega", "p_a", "p_b"]
    from models.trim import find_trim

    tr = find_trim(600, ps, model)
    d = model.rhs_si(model.to_si(tr.z), tr.u, ps)
    assert np.max(np.abs(d)) < 1e-3


def test_idas_and_cvodes_agree():
    from models.trim import find_trim

    ps = ParameterSet.paper()
    tr = find_trim(600, ps)
    t = np.linspace(0.0, 0.3, 31)
    u = tr.u + 0.3 * np.sin(2 * np.pi * 3 * t[:-1])
    a = simulate(t, u, tr.z, ps, method="cvodes")
    b = simulate(t, u, tr.z, ps, method="idas")
    assert np.max(np.abs(a["p_a"] - b["p_a"])) / np.max(a["p_a"]) < 1e-7
    assert np.max(np.abs(a["beta"] - b["beta"])) < 1e-8
