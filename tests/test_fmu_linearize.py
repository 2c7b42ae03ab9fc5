"""fmu.linearize: linearisation and trim of Model Exchange FMUs.

Agreement measure for the built-in plant: the frequency responses G(j 2 pi f) of the FMU-linearised
and the CasADi-linearised (models.linearize) open loops, u_valve -> beta and u_valve -> dp, at the
trim for beta = 600 counts (the start values the scenario would use, cosim/master.py
``_trim_start``), max over 0.1-100 Hz of |G_fmu - G_casadi| / |G_casadi|.
"""
from __future__ import annotations

import numpy as np
import pytest

from fmu.errors import FmuUsageError
from fmu.linearize import TrimError, linearize_fmu, trim_fmu
from fmu.loader import FmuPlant
from fmu_fixtures import model, params, trim


F = np.logspace(-1, 2, 121)  # Hz


def _fr(A, B, C, D, f=F):
    n = A.shape[0]
    return np.array([C @ np.linalg.solve(2j * np.pi * fk * np.eye(n) - A, B) + D for fk in f])


@pytest.fixture
def me3_at_600(fmu_me3):
    tr = trim(600)
    plant = FmuPlant.open(fmu_me3, instance_name="lin", kind="me")
    plant.setup(start_values={f"{k}_start": v for k, v in tr.x_si.items()})
    plant.set({"u_valve": tr.u})
    yield plant
    plant.close()


@pytest.mark.parametrize("method", ["auto", "fd"])
def test_builtin_me3_matches_casadi(me3_at_600, method):
    from models.linearization import linearize

    ref = linearize(600, params(), model())
    lin = linearize_fmu(me3_at_600, ["u_valve"], ["beta", "dp"], method=method)
    assert lin.method == ("dd" if method == "auto" else "fd")  # the FMU declares directional derivatives
    assert lin.state_names == ref.state_names
    G, Gref = _fr(lin.A, lin.B, lin.C, lin.D), _fr(ref.A, ref.B, ref.C, ref.D)
    rel = np.max(np.abs(G - Gref) / np.abs(Gref), axis=0).ravel()
    # measured: dd ~2e-13, fd ~4e-11 (beta and dp)
    assert np.all(rel < 1e-6), rel
    np.testing.assert_allclose(np.sort_complex(lin.poles), np.sort_complex(ref.poles_open_loop), rtol=1e-6, atol=1e-9)


def test_states_and_inputs_restored(me3_at_600):
    acc_x = me3_at_600.get(["beta", "p_a", "p_b"])
    lin = linearize_fmu(me3_at_600, ["u_valve"], ["beta"], x=np.array(list(trim(300).x_si.values())),
                        u=[trim(300).u], method="fd")
    assert lin.x0[0] == pytest.approx(trim(300).x_si["beta"])
    np.testing.assert_array_equal(me3_at_600.get(["beta", "p_a", "p_b"]), acc_x)
    assert me3_at_600.get("u_valve") == trim(600).u
    assert lin.steps["rel_step"] == 1e-6
    # the FD step is 1e-6 * max(nominal, |x|): 0.5 Pa for a pressure of 5 bar (nominal 1e5 Pa)
    ip = lin.state_names.index("p_a")
    assert lin.steps["x"][ip] == pytest.approx(1e-6 * trim(300).x_si["p_a"])


def test_fd_step_choice_is_near_optimal(me3_at_600):
    """rel_step 1e-6 sits in the flat part of the error curve (truncation ~h^2, round-off ~eps/h)."""
    dd = linearize_fmu(me3_at_600, ["u_valve"], ["beta"], method="dd")
    err = {}
    for r in (1e-3, 1e-6, 1e-10):
        fd = linearize_fmu(me3_at_600, ["u_valve"], ["beta"], method="fd", rel_step=r)
        err[r] = np.max(np.abs(fd.A - dd.A)) / np.max(np.abs(dd.A))
    assert err[1e-6] < 1e-9
    assert err[1e-6] < err[1e-3] and err[1e-6] < err[1e-10]


def test_trim_finds_steady_state(fmu_me3):
    beta = 0.9  # rad, away from the FMU's default start (the trim at 600 counts = 0.942 rad)
    with FmuPlant.open(fmu_me3, instance_name="trim", kind="me") as plant:
        plant.setup(start_values={"beta_start": beta})
        tr = trim_fmu(plant, "u_valve", "beta")
        assert tr.beta == pytest.approx(beta, abs=1e-12)
        assert tr.max_rate_residual < 1e-9
        lin = linearize_fmu(plant, ["u_valve"], ["beta"], x=tr.x, u=[tr.u])
        assert np.max(np.abs(lin.dx0 / np.array([1, 1, 1e5, 1e5, 300, 300]))) < 1e-9
        # the FMU is left where it was
        assert plant.get("p_a") == pytest.approx(plant.md and float(
            [v for v in plant.md.modelVariables if v.name == "p_a_start"][0].start))
    from models.trim import find_trim

    ref = find_trim(beta * 4000 / (2 * np.pi), params(), model())
    for name, v in zip(tr.state_names, tr.x):
        assert v == pytest.approx(ref.x_si[name], rel=1e-7, abs=1e-9), name
    assert tr.u == pytest.approx(ref.u, rel=1e-6, abs=1e-12)


def test_trim_not_converging_is_a_clear_error(me3_at_600):
    with pytest.raises(TrimError, match="trim did not converge"):
        trim_fmu(me3_at_600, "u_valve", "beta", x0=[0.9, 1.0, 3e5, 5e5, 350, 250], max_nfev=1)


def test_cs_only_fmu_is_refused(fmu_cs2):
    with FmuPlant.open(fmu_cs2, instance_name="cs") as plant:
        plant.setup()
        with pytest.raises(FmuUsageError, match="needs a Model Exchange interface; the FMU offers only Co-Simulation"):
            linearize_fmu(plant, ["u_valve"], ["beta"])


def test_unknown_names(me3_at_600):
    with pytest.raises(ValueError, match="no input 'u_valv'"):
        linearize_fmu(me3_at_600, ["u_valv"], ["beta"])
    with pytest.raises(ValueError, match="method"):
        linearize_fmu(me3_at_600, ["u_valve"], ["beta"], method="exact")


@pytest.mark.parametrize("fixture", ["arm3_2_me", "arm3_3_me"])
def test_arm3_exact_matrices(request, fixture):
    tau, J, gain = 0.02, 0.3, 1.5
    with FmuPlant.open(request.getfixturevalue(fixture), instance_name="arm", kind="me") as plant:
        plant.setup(start_values={"tau": tau, "J_hat": J, "gain": gain})
        lin = linearize_fmu(plant, ["u"], ["beta", "omega", "P"])
        assert lin.method == "fd"  # the C test FMUs do not provide directional derivatives
        names = lin.state_names
        assert sorted(names) == ["P", "beta", "omega"]
        i = {n: names.index(n) for n in names}
        A = np.zeros((3, 3))
        A[i["P"], i["P"]] = -1 / tau
        A[i["omega"], i["P"]] = 1 / J
        A[i["beta"], i["omega"]] = 1.0
        B = np.zeros((3, 1))
        B[i["P"], 0] = gain / tau
        C = np.zeros((3, 3))
        C[0, i["beta"]] = C[1, i["omega"]] = C[2, i["P"]] = 1.0
        np.testing.assert_allclose(lin.A, A, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(lin.B, B, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(lin.C, C, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(lin.D, 0, atol=1e-9)
        tr = trim_fmu(plant, "u", "beta")
        assert abs(tr.u) < 1e-12 and tr.max_rate_residual < 1e-9


def test_linear3_array_states(request):
    """FMI 3 array state x (structural size n): element-wise names and the exact A, B, C."""
    with FmuPlant.open(request.getfixturevalue("linear3_me"), instance_name="lin3", kind="me") as plant:
        plant.setup(start_values={"x0": [1.0, -0.5]})
        lin = linearize_fmu(plant, ["u"], ["y"])
        assert lin.state_names == ["x[1]", "x[2]"]
        np.testing.assert_allclose(lin.A, [[0, 1], [-4, -0.8]], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(lin.B, [[0], [1]], atol=1e-9)
        np.testing.assert_allclose(lin.C, [[1, 0]], atol=1e-9)
        np.testing.assert_allclose(lin.x0, [1.0, -0.5])
        np.testing.assert_allclose(lin.frequency_response([0.0])[0], [[0.25]], rtol=1e-9)
