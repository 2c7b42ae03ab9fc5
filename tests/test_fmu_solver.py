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
