"""The compiled controller kernels (controller/c/kernels.c) against their Python references."""
import numpy as np
import pytest

from controller import kernels
from controller.diophantine import CommonFactorError, DiophantineSolver, desired_polynomial
from controller.rls import RLS

pytestmark = pytest.mark.skipif(kernels.load() is None, reason="no C compiler: the Python path is used")


@pytest.mark.parametrize("n", [1, 2, 3, 4, 8])
@pytest.mark.parametrize("opts", [{}, {"dead_zone": 0.3}, {"cov_max": 50.0}, {"forgetting": 1.0,
                                                                               "reset_trace_min": 1e-3}])
def test_rls_kernel_matches_numpy(n, opts):
    """One update from the same state agrees to 1e-12 (only the two dot products' summation
    order differs from numpy's BLAS); over 2000 updates the two drift apart by round-off only.
    The per-update bound is a few ulps times P's conditioning: 1.1e-12 was measured on one CPU whose
    BLAS kernel sums in another order, so the bound is 1e-11."""
    rng = np.random.default_rng(n)
    fast, ref, free = RLS(n, **opts), RLS(n, **opts), RLS(n, **opts)
    assert fast._kfn is not None
    phi = np.zeros(2 * n)
    worst = 0.0
    for k in range(2000):
        phi[:] = rng.standard_normal(2 * n)
        y = float(rng.standard_normal())
        fast._Z[...] = ref._Z
        fast.update(phi, y)
        ref._update_py(phi, y)
        free.update(phi, y)
        scale = max(1.0, float(np.max(np.abs(ref._Z))))
        worst = max(worst, float(np.max(np.abs(fast._Z - ref._Z))) / scale)
        assert fast.prediction_error == pytest.approx(ref.prediction_error, rel=1e-12, abs=1e-12)
    assert worst < 1e-11
    assert (free.n_updates, free.n_skipped, free.n_resets) == (ref.n_updates, ref.n_skipped, ref.n_resets)
    np.testing.assert_allclose(free.theta, ref.theta, rtol=1e-6, atol=1e-9)


def test_rls_settings_changed_between_updates_reach_the_kernel():
    rng = np.random.default_rng(0)
    fast, ref = RLS(2), RLS(2)
    for r in (fast, ref):
        r.forgetting = 0.9
        r.dead_zone = 0.5
    for _ in range(200):
        phi, y = rng.standard_normal(4), float(rng.standard_normal())
        fast.update(phi, y)
        ref._update_py(phi, y)
    np.testing.assert_allclose(fast.theta, ref.theta, rtol=1e-12, atol=1e-14)
    assert fast.n_skipped == ref.n_skipped > 0


@pytest.mark.parametrize("n", [2, 3, 4])
def test_diophantine_kernel_is_bit_identical(n):
    rng = np.random.default_rng(10 + n)
    s = DiophantineSolver(n)
    assert s._kfn is not None
    a_star = np.zeros(2 * n)
    ast = desired_polynomial(n, 1 / 91, 12.0, 0.7)
    a_star[:ast.size] = ast
    for k in range(500):
        theta = list(np.r_[np.poly(rng.uniform(-0.95, 0.99, n))[1:], rng.uniform(-0.2, 0.2, n) * 10.0 ** rng.integers(-3, 1)])
        try:
            got = s.solve_coefficients(theta, a_star)
        except CommonFactorError:
            with pytest.raises(CommonFactorError):
                s._solve_coefficients_py(theta, a_star)
            continue
        ref = s._solve_coefficients_py(theta, a_star)
        assert got[0] == ref[0] and got[1] == ref[1] and got[2] == ref[2]


def test_diophantine_kernel_refuses_common_factors():
    s = DiophantineSolver(2)
    with pytest.raises(CommonFactorError, match="B = 0"):
        s.solve_coefficients([0.5, 0.1, 0.0, 0.0], np.array([1.0, -1.0, 0.3, 0.0]))
    # A = (1 - 0.5 q^-1)(1 - 0.2 q^-1), B = q^-1 (1 - 0.5 q^-1): a common root at 0.5
    with pytest.raises(CommonFactorError, match="common factor"):
        s.solve_coefficients([-0.7, 0.1, 1.0, -0.5], np.array([1.0, -1.0, 0.3, 0.0]))


def _closed_loop(ctrl, n_steps=1500, seed=0):
    """The controller on an exact order-2 ARMA plant with a truncating encoder: (u, theta, l, p)."""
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
        u[k] = ctrl.step(k / 91, np.floor(y[k]), ref[k])
        out.append((u[k], ctrl.theta.tolist(), ctrl.l.tolist(), ctrl.p.tolist()))
    return out, dict(ctrl.status)


@pytest.mark.parametrize("n, opts", [(2, {}), (3, {}), (2, {"dead_zone": 0.5, "cov_max": 1e3}), (4, {"forgetting": 0.95})])
def test_fused_adaptive_step_is_bit_identical_to_the_python_step(n, opts):
    from controller import AdaptiveConfig, AdaptivePolePlacement, design_lead

    def make():
        cfg = AdaptiveConfig(n=n, switch_time=3.0, lead=design_lead(1.6e-4, 0.0143, 1 / 91), **opts)
        return AdaptivePolePlacement(cfg).setup()

    fused, plain = make(), make()
    assert fused._fused is not None
    plain._fused = None
    a, sa = _closed_loop(fused)
    b, sb = _closed_loop(plain)
    assert a == b
    assert sa == sb and sa["n_updates"] > 0


def test_lapack_pointers_without_scipy_linalg_are_scipys():
    """The kernels' LAPACK comes from scipy's cython_lapack loaded without the scipy.linalg package
    (0.2 s of every run); a later ``import scipy.linalg`` reuses that module, and the addresses are
    those of the usual import."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from controller import kernels\n"
            "p = kernels.lapack_pointers()\n"
            "assert 'scipy.linalg' not in sys.modules, 'scipy.linalg was imported'\n"
            "from scipy.linalg import cython_lapack, lapack\n"
            "assert cython_lapack is sys.modules['scipy.linalg.cython_lapack']\n"
            "cap = cython_lapack.__pyx_capi__\n"
            "assert p == tuple(kernels._capsule_pointer(cap[n]) for n in ('dgetrf', 'dgecon', 'dgetrs'))\n"
            "print('ok')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_scenario_run_imports_no_scipy_linalg_or_signal(tmp_path):
    """A scenario run needs neither scipy.linalg nor scipy.signal (issue 15: 0.2 s and 1.2 s of
    import); the studies and the Python reference paths import them on use."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from cosim.api import load_scenario, simulate\n"
            "r = simulate(load_scenario('paper-fig7', {'duration': 0.5}))\n"
            "bad = [m for m in ('scipy.linalg', 'scipy.signal') if m in sys.modules]\n"
            "assert not bad, bad\n"
            "print(r.summary['status'])\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0 and r.stdout.strip().endswith("ok"), r.stderr
