"""The controller's compiled core (controller/c/controller_core.[ch]) against its numpy oracles
(controller/reference.py), and the core's own rules (C99 + libm, no globals, no malloc)."""
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from controller import kernels
from controller.diophantine import CommonFactorError, DiophantineSolver, desired_polynomial
from controller.reference import AdaptiveReference, diophantine_reference, rls_update_reference
from controller.rls import RLS

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("n", [1, 2, 3, 4, 8])
@pytest.mark.parametrize("opts", [{}, {"dead_zone": 0.3}, {"cov_max": 50.0}, {"forgetting": 1.0,
                                                                               "reset_trace_min": 1e-2}])
def test_rls_kernel_matches_numpy(n, opts):
    """One update from the same state agrees with the oracle to 1e-11 relative (only the two dot
    products' summation order differs from numpy's BLAS, times P's conditioning); over 2000 updates
    the two drift apart by round-off only, with the same skips and resets."""
    rng = np.random.default_rng(n)
    fast, free = RLS(n, **opts), RLS(n, **opts)
    kw = dict(forgetting=fast.forgetting, dead_zone=fast.dead_zone, cov_max=fast.cov_max,
              reset_trace_min=fast.reset_trace_min, P0=fast.P0)
    ref = fast.P0 * np.eye(2 * n + 1, 2 * n)   # [P; theta^T] of the oracle, stepped alongside
    ref_free = ref.copy()
    counts = {"skipped": 0, "updated": 0, "reset": 0}
    phi = np.zeros(2 * n)
    worst = 0.0
    for k in range(2000):
        phi[:] = rng.standard_normal(2 * n)
        y = float(rng.standard_normal())
        fast._Z[...] = ref
        fast.update(phi, y)
        e, _ = rls_update_reference(ref, phi, y, **kw)
        scale = max(1.0, float(np.max(np.abs(ref))))
        worst = max(worst, float(np.max(np.abs(fast._Z - ref))) / scale)
        assert fast.prediction_error == pytest.approx(e, rel=1e-12, abs=1e-12)
        free.update(phi, y)
        counts[rls_update_reference(ref_free, phi, y, **kw)[1]] += 1
    assert worst < 1e-11
    assert (free.n_updates, free.n_skipped, free.n_resets) == (counts["updated"] + counts["reset"],
                                                               counts["skipped"], counts["reset"])
    np.testing.assert_allclose(free.theta, ref_free[2 * n], rtol=1e-6, atol=1e-9)
    if "dead_zone" in opts:
        assert counts["skipped"] > 0
    if "reset_trace_min" in opts:
        assert counts["reset"] > 0


def test_rls_settings_changed_between_updates_reach_the_kernel():
    rng = np.random.default_rng(0)
    fast = RLS(2)
    fast.forgetting = 0.9
    fast.dead_zone = 0.5
    ref = 1e4 * np.eye(5, 4)
    skipped = 0
    for _ in range(200):
        phi, y = rng.standard_normal(4), float(rng.standard_normal())
        fast.update(phi, y)
        skipped += rls_update_reference(ref, phi, y, 0.9, 0.5)[1] == "skipped"
    np.testing.assert_allclose(fast.theta, ref[4], rtol=1e-9, atol=1e-12)
    assert fast.n_skipped == skipped > 0


def test_rls_reset_and_views_are_the_c_state():
    r = RLS(2, P0=10.0, theta0=[0.1, 0.2, 0.3, 0.4])
    r.update(np.array([1.0, -2.0, 0.5, 0.25]), 3.0)
    assert r.n_updates == 1 and r.prediction_error != 0.0 and r.trace < 40.0
    r.reset([1.0, 2.0, 3.0, 4.0])
    assert r.theta.tolist() == [1.0, 2.0, 3.0, 4.0] and r.trace == 40.0
    assert (r.n_updates, r.prediction_error) == (0, 0.0)
    with pytest.raises(ValueError, match="phi must have 2n = 4"):
        r.update([1.0, 2.0], 0.0)
    with pytest.raises(ValueError, match="1..8"):
        RLS(9)


def _theta_cases(n, rng, count):
    for _ in range(count):
        yield list(np.r_[np.poly(rng.uniform(-0.95, 0.99, n))[1:],
                         rng.uniform(-0.2, 0.2, n) * 10.0 ** rng.integers(-3, 1)])


@pytest.mark.parametrize("n", [1, 2, 3, 4, 8])
def test_diophantine_kernel_matches_numpy(n):
    """The compiled solve (own LU, exact 1-norm condition number) against np.linalg on the same
    equilibrated Sylvester matrix: the solution to 1e-10 relative (times the forward-error growth
    eps cond beyond cond 1e4), cond to 1e-8; the same refusals."""
    rng = np.random.default_rng(10 + n)
    s = DiophantineSolver(n)
    a_star = np.zeros(2 * n)
    a_star[0] = 1.0
    if n >= 2:
        a_star[:] = desired_polynomial(n, 1 / 91, 12.0, 0.7)
    solved = 0
    for theta in _theta_cases(n, rng, 300):
        try:
            l, p, cond = s.solve_coefficients(theta, a_star)
        except CommonFactorError as exc:
            with pytest.raises(CommonFactorError):
                diophantine_reference(theta, a_star, s.cond_max)
            assert exc.cond == s.last_cond
            continue
        lr, pr, cr = diophantine_reference(theta, a_star, s.cond_max)
        tol = 1e-10 * max(1.0, cond / 1e4)
        x, xr = np.r_[l, p], np.r_[lr, pr]
        assert np.max(np.abs(x - xr)) <= tol * np.max(np.abs(xr)), (theta, cond)
        assert cond == pytest.approx(cr, rel=max(1e-8, 1e-14 * cond))
        solved += 1
    assert solved > 200


def test_diophantine_kernel_refuses_common_factors():
    s = DiophantineSolver(2)
    with pytest.raises(CommonFactorError, match="B = 0"):
        s.solve_coefficients([0.5, 0.1, 0.0, 0.0], np.array([1.0, -1.0, 0.3, 0.0]))
    assert s.last_cond == math.inf
    # A = (1 - 0.5 q^-1)(1 - 0.2 q^-1), B = q^-1 (1 - 0.5 q^-1): a common root at 0.5
    with pytest.raises(CommonFactorError, match="common factor"):
        s.solve_coefficients([-0.7, 0.1, 1.0, -0.5], np.array([1.0, -1.0, 0.3, 0.0]))
    with pytest.raises(ValueError, match="2n = 4"):
        s.solve_coefficients([0.1, 0.2, 0.3], [1.0, 0.0, 0.0, 0.0])


def _plant_loop(ctrl, n_steps=1500, seed=0, truncate=True):
    """The controller on an exact order-3 ARMA plant (eq. 18), optionally with a truncating encoder:
    the list of (u, theta, l, p) and the final status."""
    from controller import reduced_arma

    a, b = reduced_arma(1.6e-4, 0.0143, 1 / 91)
    rng = np.random.default_rng(seed)
    ref = 600 + 70 * np.sin(2 * np.pi * np.arange(n_steps) / 91) + rng.standard_normal(n_steps)
    y = np.full(n_steps, 600.0)
    u = np.zeros(n_steps)
    out = []
    for k in range(n_steps):
        if k >= 3:
            y[k] = -sum(a[i] * y[k - 1 - i] for i in range(3)) + sum(b[i] * u[k - 1 - i] for i in range(3))
        u[k] = ctrl.step(k / 91, np.floor(y[k]) if truncate else y[k], ref[k])
        out.append((u[k], ctrl.theta.tolist(), ctrl.l.tolist(), ctrl.p.tolist()))
    return out, dict(ctrl.status)


def _config(n, **opts):
    from controller import AdaptiveConfig, design_lead

    return AdaptiveConfig(n=n, switch_time=3.0, lead=design_lead(1.6e-4, 0.0143, 1 / 91), **opts)


@pytest.mark.parametrize("n, opts", [(2, {}), (3, {}), (2, {"cov_max": 1e3}), (4, {"forgetting": 0.95})])
def test_adaptive_step_matches_the_python_reference(n, opts):
    """The compiled adaptive step (RLS, eq. 20, eq. 12, the lead before the switch) against the
    numpy reference of the same step, in closed loop on an exact plant without encoder truncation
    (no discontinuity, so round-off stays round-off): the same outputs to 1e-7 and the same
    counters."""
    from controller import AdaptivePolePlacement

    ctrl = AdaptivePolePlacement(_config(n, **opts)).setup()
    ref = AdaptiveReference(_config(n, **opts), ctrl.a_star, ctrl.lead.l, ctrl.lead.p)

    class RefCtrl:
        def step(self, t, y, yr):
            return ref.step(t, y, yr)

        theta = property(lambda self: ref.good.copy())
        l = property(lambda self: ref.comp.l)
        p = property(lambda self: ref.comp.p)
        status = property(lambda self: dict(ref.counts, last_cond=ref.last_cond))

    got, st = _plant_loop(ctrl, truncate=False)
    want, sr = _plant_loop(RefCtrl(), truncate=False)
    u, ur = np.array([r[0] for r in got]), np.array([r[0] for r in want])
    np.testing.assert_allclose(u, ur, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose([r[1] for r in got], [r[1] for r in want], rtol=1e-6, atol=1e-9)
    assert {k: st[k] for k in ("n_updates", "n_fallbacks", "n_nonfinite")} == {
        k: sr[k] for k in ("n_updates", "n_fallbacks", "n_nonfinite")}
    assert st["n_updates"] > 0
    if sr["last_cond"] < 1e6:
        assert st["last_cond"] == pytest.approx(sr["last_cond"], rel=1e-6)
    else:  # a numerically singular matrix's condition number has no digits to compare
        assert (st["last_cond"] > ctrl.config.cond_max) == (sr["last_cond"] > ctrl.config.cond_max)


@pytest.mark.parametrize("n, opts", [(2, {}), (3, {"dead_zone": 0.5, "cov_max": 1e3})])
def test_external_estimator_path_is_bit_identical_to_the_builtin_rls(n, opts):
    """An estimator running in Python (here an RLS object of its own) hands its estimate to the
    compiled design: the same closed loop, bit for bit, as the RLS inside the C context."""
    from controller import AdaptivePolePlacement

    cfg = _config(n, **opts)
    builtin = AdaptivePolePlacement(cfg).setup()
    own = RLS(n, cfg.forgetting, cfg.P0, cfg.theta0, cfg.dead_zone, cfg.cov_max)
    external = AdaptivePolePlacement(_config(n, **opts), estimator=own).setup()
    a, sa = _plant_loop(builtin)
    b, sb = _plant_loop(external)
    assert a == b
    assert sa == sb and sa["n_updates"] > 0


def test_core_is_plain_c99_without_globals_or_malloc(tmp_path):
    """controller_core.c compiles as strict C99 without warnings and needs nothing but libm (and
    the compiler's own memcpy/memset): no globals, no allocation, no I/O (issue 25 compiles it
    into a controller FMU)."""
    cc = shutil.which("gcc")
    if cc is None:
        pytest.skip("no gcc")
    obj = tmp_path / "core.o"
    src = kernels.SOURCES[0]
    subprocess.run([cc, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-c", str(src),
                    "-o", str(obj)], check=True, capture_output=True, text=True)
    nm = subprocess.run(["nm", str(obj)], check=True, capture_output=True, text=True).stdout.split("\n")
    undefined = {ln.split()[-1] for ln in nm if ln.strip().startswith("U ")}
    assert undefined <= {"memcpy", "memmove", "memset", "fabs", "sqrt"}, undefined
    data = [ln for ln in nm if len(ln.split()) == 3 and ln.split()[1] in "BbDdCG"]
    assert not data, f"global or static data: {data}"


def test_scenario_run_imports_no_scipy_linalg_or_signal(tmp_path):
    """A scenario run needs neither scipy.linalg nor scipy.signal (issue 15: 0.2 s and 1.2 s of
    import); the studies and the Python reference paths import them on use."""
    import sys

    code = ("import sys\n"
            "from cosim.api import load_scenario, simulate\n"
            "r = simulate(load_scenario('paper-fig7', {'duration': 0.5}))\n"
            "bad = [m for m in ('scipy.linalg', 'scipy.signal', 'scipy.linalg.cython_lapack') if m in sys.modules]\n"
            "assert not bad, bad\n"
            "print(r.summary['status'])\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))  # this checkout's code, also from another worktree
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path,
                       env=env)
    assert r.returncode == 0 and r.stdout.strip().endswith("ok"), r.stderr
