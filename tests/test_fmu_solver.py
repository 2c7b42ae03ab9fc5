"""The CS FMU's integration methods (fmu.build.SOLVERS): accuracy and step statistics.

The integrator runs on the FMU's own sources through bench/solver_harness.py (the FMI interface
has no variables for the statistics). The accuracy cases are those of tests/test_fmu_accuracy.py
(the 1100-count step reaches the end stop, where the methods differ most).
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

from fmu.build import DEFAULT_SOLVER, SOLVERS, build_fmu
from fmu_fixtures import TOL, H, model, params, reference, relative_errors, trim

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
from solver_harness import SolverHarness, plant_parameter_vector  # noqa: E402

CASE = (1100, "step", 0.5)


def _run(path, case=CASE):
    t, u, Yref = reference(*case)
    tr = trim(case[0])
    hz = SolverHarness(path)
    r = hz.run(u, [tr.x_si[s] for s in model().state_names], plant_parameter_vector(params()), H)
    assert r.rc == 0
    err = relative_errors(r.Y, Yref, model().output_names)
    return hz, r, err, len(u)


@pytest.mark.parametrize("solver", [DEFAULT_SOLVER, "rodas4"])
def test_methods_within_tolerance_with_statistics(fmu_cache, solver):  # noqa: F811
    hz, r, err, n = _run(build_fmu(2, "cs", solver=solver, cache_dir=fmu_cache))
    assert hz.method == solver
    worst = max(err, key=err.get)
    assert err[worst] <= TOL, f"{solver}: {worst} {err[worst]:.2e}"
    st = r.per_step(n)
    # about one internal step per fine step, few rejections (at the impact)
    assert 1.0 <= st["accepted"] < 1.2 and st["rejected"] < 0.05, st
    attempts = r.steps + r.rejected
    assert r.factorisations == attempts   # one LU per attempt (each has its own h)
    # df/dz and f(z0) once per start point (a rejected attempt retries from the same point with
    # them), then the stages' own evaluations of f at every attempt: RODAS4 five, ROS4 two (its
    # last two stages share their argument)
    per_attempt = 5 if solver == "rodas4" else 2
    assert r.jacobians == r.steps and r.f_evals == r.steps + per_attempt * attempts

def test_w_method_keeps_its_jacobian(fmu_cache):  # noqa: F811
    """ROS3PW evaluates df/dz only every JAC_MAX_AGE (20) steps or after a rejection."""
    hz, r, err, n = _run(build_fmu(2, "cs", solver="ra3pw", cache_dir=fmu_cache), (600, "sine", 0.5))
    assert r.jacobians < 0.1 * (r.steps + r.rejected)
    assert max(err.values()) <= TOL


def test_unknown_solver_refused(tmp_path):
    with pytest.raises(ValueError, match="solver"):
        build_fmu(2, "cs", solver="euler", cache_dir=tmp_path)
    assert set(SOLVERS) >= {"ros4l", "rodas4", "ra3pw", "ra34pw2"}


@pytest.mark.parametrize("solver", [DEFAULT_SOLVER, "rodas4"])
def test_block_factorisation_matches_the_pivoted_lu(fmu_cache, solver):  # noqa: F811
    """The built-in plant's Newton matrix is factorised block-wise (chambers A and B decoupled,
    PLANT_BLOCK_LU, fmu/ccode.py): the trajectory through the end-stop impact is that of the
    pivoted 6x6 LU (-DPLANT_BLOCK_LU=0) to round-off, with the same step statistics."""
    import numpy as np

    from fmu.ccode import block_lu_applies

    path = build_fmu(2, "cs", solver=solver, cache_dir=fmu_cache)
    import casadi as ca

    m = model()
    assert block_lu_applies(m, ca.jacobian(m.expr["zdot"], m.expr["z"]).sparsity())
    t, u, Yref = reference(*CASE)
    tr = trim(CASE[0])
    x0, p = [tr.x_si[s] for s in m.state_names], plant_parameter_vector(params())
    blk = SolverHarness(path).run(u, x0, p, H)
    lu = SolverHarness(path, defines=["PLANT_BLOCK_LU=0"]).run(u, x0, p, H)
    assert blk.rc == lu.rc == 0
    scale = np.max(np.abs(lu.Y), axis=0) + 1e-300
    assert np.max(np.abs(blk.Y - lu.Y) / scale) < 1e-9
    assert abs(blk.steps - lu.steps) <= 2 and abs(blk.rejected - lu.rejected) <= 2


def test_cached_input_terms_change_nothing(fmu_cache):  # noqa: F811
    """plant_pre's (u, p) terms are kept while u and p stay the same (plant_solver.c eval_pre): the
    trajectory is bit for bit the one that evaluates them at every communication step
    (-DPLANT_PRE_CACHE=0), over an input that changes at the controller samples."""
    import numpy as np

    path = build_fmu(2, "cs", cache_dir=fmu_cache)
    t, u, _ = reference(*CASE)
    assert 1 < len(np.unique(u)) < len(u)   # held over several steps, and changing
    tr = trim(CASE[0])
    x0, p = [tr.x_si[s] for s in model().state_names], plant_parameter_vector(params())
    cached = SolverHarness(path).run(u, x0, p, H)
    every = SolverHarness(path, defines=["PLANT_PRE_CACHE=0"]).run(u, x0, p, H)
    assert cached.rc == every.rc == 0
    np.testing.assert_array_equal(cached.Y, every.Y)
    assert (cached.steps, cached.f_evals) == (every.steps, every.f_evals)


def _me_at_trim(path, params_before_init=None, beta=600.0, du=0.3):
    """An FMI 3 ME instance in continuous-time mode at the trim of ``beta`` (input trim + du)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Model

    md = read_model_description(str(path))
    fmu = FMU3Model(guid=md.instantiationToken, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="p")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.instantiate()
    tr = trim(beta)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.setFloat64([vr[f"{s}_start"] for s in model().state_names], [tr.x_si[s] for s in model().state_names])
    fmu.setFloat64([vr["u_valve"]], [tr.u + du])
    for k, v in (params_before_init or {}).items():
        fmu.setFloat64([vr[k]], [v])
    fmu.exitInitializationMode()
    fmu.updateDiscreteStates()
    fmu.enterContinuousTimeMode()
    return fmu, vr


def test_parameter_changes_reach_the_kept_terms(fmu_me3):  # noqa: F811
    """The p-only terms kept between derivative calls (plant_solver.c eval_pre) are keyed on the
    parameters' generation (PlantCore.p_gen): a parameter set in continuous-time mode, an FMU
    state restored and a Reset each give the derivatives of a fresh instance with those
    parameters, bit for bit; among them the case where a restored state's generation repeats the
    one the kept terms were made for (set, evaluate, restore, set another parameter)."""
    import ctypes

    import numpy as np

    nx = model().nx

    def derivatives(f):
        dx = (ctypes.c_double * nx)()
        f.getContinuousStateDerivatives(dx, nx)
        return np.array(dx)

    def fresh(changes):
        f, _ = _me_at_trim(fmu_me3, changes)
        d = derivatives(f)
        f.terminate()
        f.freeInstance()
        return d

    # kappa enters the p-only terms (plant_ppre), valve_area_max the (u, p) ones (plant_pre)
    ka, av = {"kappa": 1.3}, {"valve_area_max": 6.0e-6}
    fmu, vr = _me_at_trim(fmu_me3)
    dx0 = derivatives(fmu)
    s0 = fmu.getFMUState()
    fmu.setFloat64([vr["kappa"]], [ka["kappa"]])
    dxk = derivatives(fmu)
    assert not np.array_equal(dxk, dx0)
    np.testing.assert_array_equal(dxk, fresh(ka))
    fmu.setFMUState(s0)                          # kappa back to its default, the generation of s0 ...
    fmu.setFloat64([vr["valve_area_max"]], [av["valve_area_max"]])   # ... the one kappa's terms have
    dxa = derivatives(fmu)
    np.testing.assert_array_equal(dxa, fresh(av))
    assert not np.array_equal(dxa, dx0) and not np.array_equal(dxa, dxk)
    fmu.setFloat64([vr["valve_area_max"]], [av["valve_area_max"]])   # the same value again
    np.testing.assert_array_equal(derivatives(fmu), dxa)
    fmu.setFMUState(s0)
    np.testing.assert_array_equal(derivatives(fmu), dx0)
    fmu.setFloat64([vr["valve_area_max"]], [av["valve_area_max"]])
    np.testing.assert_array_equal(derivatives(fmu), dxa)   # terms kept for the generation after s0's
    fmu.reset()                                  # defaults, generation 0 again; kappa then takes the next
    tr = trim(600.0)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.setFloat64([vr[f"{s}_start"] for s in model().state_names], [tr.x_si[s] for s in model().state_names])
    fmu.setFloat64([vr["u_valve"]], [tr.u + 0.3])
    fmu.setFloat64([vr["kappa"]], [ka["kappa"]])
    fmu.exitInitializationMode()
    fmu.updateDiscreteStates()
    fmu.enterContinuousTimeMode()
    np.testing.assert_array_equal(derivatives(fmu), dxk)
    fmu.freeFMUState(s0)
    fmu.terminate()
    fmu.freeInstance()


def test_parameter_change_mid_run_in_a_cs_step(fmu_cs2):  # noqa: F811
    """A parameter set between two doStep calls is used by the next step: the run equals the one
    whose kept terms are dropped on purpose (an FMU state saved and restored right after the
    change) and differs from the run that keeps the old value."""
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu_cs2))
    d = extract(str(fmu_cs2))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    tr = trim(600.0)
    out = [vr["beta"], vr["p_a"], vr["p_b"]]

    def run(change, restore):
        f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="p")
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.setReal([vr[f"{s}_start"] for s in model().state_names], [tr.x_si[s] for s in model().state_names])
        f.exitInitializationMode()
        t, Y = 0.0, []
        for k in range(200):
            f.setReal([vr["u_valve"]], [tr.u + 0.3])
            if k == 100 and change:
                f.setReal([vr["kappa"]], [1.3])   # a parameter of the p-only terms (plant_ppre)
                if restore:
                    s = f.getFMUstate()
                    f.setFMUstate(s)
                    f.freeFMUstate(s)
            f.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            t += H
            Y.append(f.getReal(out))
        f.terminate()
        f.freeInstance()
        return np.array(Y)

    same, changed, restored = run(False, False), run(True, False), run(True, True)
    np.testing.assert_array_equal(changed, restored)
    np.testing.assert_array_equal(changed[:100], same[:100])
    assert not np.array_equal(changed[100:], same[100:])
