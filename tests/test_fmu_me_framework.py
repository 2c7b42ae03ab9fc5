"""The Model Exchange FMU on the project's one FMI framework (issue 22): the same sources as the FMI
3.0 Co-Simulation FMU built for the other interface, FMPy's own integrator against the CasADi
reference, directional and adjoint derivatives against CasADi's Jacobian, and FMU states."""
from __future__ import annotations

import ctypes
import xml.etree.ElementTree as ET
import zipfile

import casadi as ca
import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi3 import FMU3Model

from fmu_fixtures import H, TOL, model, params, relative_errors, trim
from models.simulate import simulate


def _sources(path):
    with zipfile.ZipFile(path) as zf:
        bd = ET.fromstring(zf.read("sources/buildDescription.xml"))
        return [f.get("name") for f in bd.iter("SourceFile")], zf.namelist()


def test_me_and_cs3_are_one_framework(fmu_me3, fmu_cs3):
    """One set of C sources for both interfaces; no wrapper of CasADi's FMU exporter."""
    me, names = _sources(fmu_me3)
    cs, _ = _sources(fmu_cs3)
    assert me == cs and "fmi_instance.c" in me and "plant_core.c" in me
    assert not any(n.endswith("_wrap.c") for n in names), names


def _open(path, name="me"):
    md = read_model_description(str(path))
    d = extract(str(path))
    fmu = FMU3Model(guid=md.instantiationToken, unzipDirectory=d, modelIdentifier=md.modelExchange.modelIdentifier,
                    instanceName=name)
    fmu.instantiate()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vr


def _initialised(path, beta=600.0, du=0.3):
    fmu, vr = _open(path)
    tr = trim(beta)
    fmu.enterInitializationMode(startTime=0.0)
    names = [f"{s}_start" for s in model().state_names]
    fmu.setFloat64([vr[n] for n in names], [tr.x_si[s] for s in model().state_names])
    fmu.setFloat64([vr["u_valve"]], [tr.u + du])
    fmu.exitInitializationMode()
    fmu.updateDiscreteStates()
    fmu.enterContinuousTimeMode()
    return fmu, vr


def test_fmpy_cvode_matches_the_casadi_reference(fmu_me3):
    """FMPy's CVODE integrates the ME FMU to within the accuracy the CS FMUs are held to (TOL = 1e-6
    relative, fmu_fixtures), here for a 0.3 V step of the valve held from t = 0 at midstroke, over
    0.2 s. At relative_tolerance 1e-9; at the DefaultExperiment's 1e-8 CVODE's own error is 1.1e-6
    on dp and force (the small difference of two large pressures), the same to three digits with
    the ME FMU CasADi's exporter built before issue 22, 2.9e-7 at 1e-9."""
    n_out, every = 200, 10
    t = np.arange(n_out * every + 1) * H
    tr = trim(600)
    u = np.full(len(t) - 1, tr.u + 0.3)
    m = model()
    ref = simulate(t, u, tr.z, params(), m, rtol=1e-12, atol=1e-14)
    Yref = np.asarray(m.h.map(n_out)(ref.z[every::every].T, u[None, :n_out], params().vector())).T
    names = m.output_names
    start = {f"{s}_start": tr.x_si[s] for s in m.state_names}
    start["u_valve"] = tr.u + 0.3
    res = fmpy.simulate_fmu(str(fmu_me3), stop_time=t[-1], output_interval=every * H, output=names,
                            start_values=start, relative_tolerance=1e-9)
    assert res["time"][0] == 0.0
    Y = np.column_stack([np.interp(t[every::every], res["time"], res[n]) for n in names])
    err = relative_errors(Y, Yref, names)
    worst = max(err, key=err.get)
    assert err[worst] <= TOL, (worst, err)
    assert abs(Yref[-1, names.index("p_a")] - Yref[0, names.index("p_a")]) > 1e4  # the step moved the plant


def _casadi_jacobian(fmu, vr):
    """d(dx/dt, y)/d(x, u) in SI from CasADi at the FMU's current states and input."""
    m = model()
    x = np.array(fmu.getFloat64([vr[s] for s in m.state_names]))
    u = fmu.getFloat64([vr["u_valve"]])[0]
    z, uu, p = m.expr["z"], m.expr["u"], m.expr["p"]
    S = np.diag(m.scale)
    F = ca.Function("F", [z, uu, p], [ca.jacobian(m.expr["zdot"], ca.vertcat(z, uu)),
                                      ca.jacobian(m.expr["y"], ca.vertcat(z, uu))])
    Jf, Jy = (np.asarray(a) for a in F(x / m.scale, u, params().vector()))
    nx = m.nx
    A = S @ Jf[:, :nx] @ np.linalg.inv(S)
    B = S @ Jf[:, nx:]
    C = Jy[:, :nx] @ np.linalg.inv(S)
    D = Jy[:, nx:]
    return np.vstack([np.hstack([A, B]), np.hstack([C, D])])


def test_directional_and_adjoint_derivatives_match_casadi(fmu_me3):
    fmu, vr = _initialised(fmu_me3)
    m = model()
    unknowns = [vr[f"der({s})"] for s in m.state_names] + [vr[n] for n in m.output_names]
    knowns = [vr[s] for s in m.state_names] + [vr["u_valve"]]
    want = _casadi_jacobian(fmu, vr)
    J = np.column_stack([fmu.getDirectionalDerivative(unknowns, knowns, list(np.eye(len(knowns))[j]))
                         for j in range(len(knowns))])
    scale = np.maximum(np.abs(want).max(axis=1, keepdims=True), 1e-300)
    assert np.max(np.abs(J - want) / scale) < 1e-12
    JT = np.column_stack([fmu.getAdjointDerivative(unknowns, knowns, list(np.eye(len(unknowns))[i]), len(knowns))
                          for i in range(len(unknowns))])
    np.testing.assert_array_equal(JT, J.T)
    with pytest.raises(Exception):
        fmu.getDirectionalDerivative([vr["p_supply"]], [vr["beta"]], [1.0])  # a parameter is no unknown
    fmu.terminate()
    fmu.freeInstance()


def test_kept_jacobian_follows_every_change(fmu_me3):
    """The FMU evaluates its Jacobian once per point for the columns asked one call each
    (plant_core.c core_jacobian): after a change of the states, the input, a parameter or an FMU
    state restored, the directional derivatives are those of a fresh instance at that point, bit
    for bit, and not the kept ones."""
    m = model()
    nx = m.nx
    vec = ctypes.c_double * nx

    def jacobian(fmu, vr):
        unknowns = [vr[f"der({s})"] for s in m.state_names] + [vr[n] for n in m.output_names]
        knowns = [vr[s] for s in m.state_names] + [vr["u_valve"]]
        return np.column_stack([fmu.getDirectionalDerivative(unknowns, knowns, list(np.eye(len(knowns))[j]))
                                for j in range(len(knowns))])

    def fresh(x, u, p_supply):
        f2, vr2 = _initialised(fmu_me3)
        f2.setContinuousStates(vec(*x), nx)
        f2.setFloat64([vr2["u_valve"], vr2["p_supply"]], [u, p_supply])
        J = jacobian(f2, vr2)
        f2.terminate()
        f2.freeInstance()
        return J

    fmu, vr = _initialised(fmu_me3)
    x0 = vec()
    fmu.getContinuousStates(x0, nx)
    x0 = np.array(x0)
    u0, ps0 = fmu.getFloat64([vr["u_valve"], vr["p_supply"]])
    J0 = jacobian(fmu, vr)
    np.testing.assert_array_equal(jacobian(fmu, vr), J0)   # kept: the same numbers
    blob = fmu.serializeFMUState(fmu.getFMUState())
    x1 = x0 * (1 + 1e-3 * np.arange(1, nx + 1))
    fmu.setContinuousStates(vec(*x1), nx)
    J1 = jacobian(fmu, vr)
    fmu.setFloat64([vr["u_valve"]], [u0 + 0.2])
    J2 = jacobian(fmu, vr)
    fmu.setFloat64([vr["p_supply"]], [ps0 * 1.05])
    J3 = jacobian(fmu, vr)
    for a, b in ((J0, J1), (J1, J2), (J2, J3)):
        assert not np.array_equal(a, b)
    np.testing.assert_array_equal(J1, fresh(x1, u0, ps0))
    np.testing.assert_array_equal(J2, fresh(x1, u0 + 0.2, ps0))
    np.testing.assert_array_equal(J3, fresh(x1, u0 + 0.2, ps0 * 1.05))
    fmu.setFMUState(fmu.deserializeFMUState(blob))
    np.testing.assert_array_equal(jacobian(fmu, vr), J0)
    fmu.terminate()
    fmu.freeInstance()


def test_fmu_state_restores_derivatives_bit_for_bit(fmu_me3):
    fmu, vr = _initialised(fmu_me3)
    nx = model().nx
    vec = ctypes.c_double * nx

    def derivatives():
        dx = vec()
        fmu.getContinuousStateDerivatives(dx, nx)
        return np.array(dx)

    dx0 = derivatives()
    blob = fmu.serializeFMUState(fmu.getFMUState())
    x = vec()
    fmu.getContinuousStates(x, nx)
    fmu.setTime(0.01)
    fmu.setContinuousStates(vec(*(1.01 * np.array(x))), nx)
    fmu.setFloat64([vr["u_valve"]], [2.0])
    assert not np.array_equal(derivatives(), dx0)
    fmu.setFMUState(fmu.deserializeFMUState(blob))
    np.testing.assert_array_equal(derivatives(), dx0)
    fmu.terminate()
    fmu.freeInstance()


def test_each_build_refuses_the_other_interface(fmu_me3, fmu_cs3):
    md = read_model_description(str(fmu_cs3))
    cs_as_me = FMU3Model(guid=md.instantiationToken, unzipDirectory=extract(str(fmu_cs3)),
                         modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    with pytest.raises(Exception):
        cs_as_me.instantiate()
    md = read_model_description(str(fmu_me3))
    me_as_cs = fmpy.fmi3.FMU3Slave(guid=md.instantiationToken, unzipDirectory=extract(str(fmu_me3)),
                                   modelIdentifier=md.modelExchange.modelIdentifier, instanceName="x")
    with pytest.raises(Exception):
        me_as_cs.instantiate()
