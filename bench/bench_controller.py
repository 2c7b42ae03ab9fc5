"""Microseconds per 91 Hz controller update (RLS eq. 16-17 + Diophantine eq. 19-20 + compensator
eq. 12) of :class:`controller.AdaptivePolePlacement`, for n = 2, 3, 4: the compiled step with its
built-in RLS (the run path), the same with the RLS as a Python object handing its estimate to the
compiled design (the path of the other estimators), and the numpy reference of the step
(:class:`controller.reference.AdaptiveReference`, the tests' oracle); with np.linalg.solve of the
same 2n x 2n size in the same process as a baseline (the ratios are robust to machine load).

The last column checks the compiled Diophantine solve (own LU, exact condition number) against
np.linalg.solve on the Sylvester matrix of eq. 20 for the final estimate: the largest coefficient
difference relative to ``eps * cond``.

Run: ``.venv/bin/python bench/bench_controller.py``
"""
import math
import timeit

import numpy as np

from controller import AdaptiveConfig, AdaptivePolePlacement, DiophantineSolver, LatticeFilter, sylvester_matrix
from controller.lattice import CovarianceLattice
from controller.reference import AdaptiveReference
from controller.rls import RLS


def bench(n, number=20000, repeat=5, python=False, external=False):
    rng = np.random.default_rng(0)
    theta0 = np.r_[np.poly(rng.uniform(0.2, 0.9, n))[1:], rng.uniform(0.05, 0.2, n)]
    cfg = AdaptiveConfig(n=n, switch_time=0.0, forgetting=0.99, theta0=tuple(theta0))
    own = RLS(n, cfg.forgetting, cfg.P0, cfg.theta0) if external else None
    ctrl = AdaptivePolePlacement(cfg, estimator=own).setup()
    if python:  # the numpy reference of the same step (the tests' oracle)
        ctrl = AdaptiveReference(cfg, ctrl.a_star, ctrl.lead.l, ctrl.lead.p)
    ys = rng.standard_normal(number * repeat // 4 + 20)
    state = {"k": 0}

    def one():
        k = state["k"]
        ctrl.step(1.0, ys[k], 0.0)
        state["k"] = k + 1

    for _ in range(10):
        one()
    t = min(timeit.repeat(one, number=number // 4, repeat=repeat)) / (number // 4) * 1e6
    M = np.eye(2 * n) + 0.1 * rng.standard_normal((2 * n, 2 * n))
    v = rng.standard_normal(2 * n)
    tb = min(timeit.repeat(lambda: np.linalg.solve(M, v), number=5000, repeat=repeat)) / 5000 * 1e6
    # Agreement of the fast solve with np.linalg.solve (same equilibration-free system).
    if python:
        return t, tb, dict(ctrl.counts, last_cond=ctrl.last_cond), math.nan
    th = ctrl.rls.theta
    l, p, cond = DiophantineSolver(n).solve(th[:n], th[n:], ctrl.a_star)
    ref = np.linalg.solve(sylvester_matrix(th[:n], th[n:]), ctrl.a_star)
    err = float(np.abs(np.r_[l, p] - ref).max()) / (np.finfo(float).eps * cond
                                                     * max(1.0, float(np.abs(ref).max())))
    return t, tb, ctrl.status, err


def bench_lattice(n_max, number=2000, repeat=5):
    """Microseconds per sample: the pre-windowed two-channel LSL (LatticeFilter) and the exact
    covariance-window QR lattice (CovarianceLattice) that J_N of Fig. 5 uses."""
    rng = np.random.default_rng(0)
    u, y = rng.standard_normal(4096), rng.standard_normal(4096)
    out = []
    for cls in (LatticeFilter, CovarianceLattice):
        f = cls(n_max, 0.99)
        state = {"k": 0}

        def one():
            k = state["k"] & 4095
            f.update(u[k], y[k])
            state["k"] += 1

        for _ in range(50):
            one()
        out.append(min(timeit.repeat(one, number=number, repeat=repeat)) / number * 1e6)
    return out


if __name__ == "__main__":
    print(f"{'n':>2}  {'update [us]':>12}  {'Python estimator':>21}  {'numpy path [us]':>16}  "
          f"{'np.linalg.solve [us]':>21}  {'ratio':>6}  {'x numpy':>8}")
    for n in (2, 3, 4):
        t, tb, st, err = bench(n)
        tk = bench(n, external=True)[0]
        tp = bench(n, python=True)[0]
        print(f"{n:>2}  {t:>12.1f}  {tk:>21.1f}  {tp:>16.1f}  {tb:>21.2f}  {t / tb:>6.1f}  {t / tp:>8.2f}  "
              f"(updates {st['n_updates']}, fallbacks {st['n_fallbacks']}, "
              f"cond {st['last_cond']:.3g}, |x - x_ref| / (eps cond |x|) {err:.2g})")
    for nm in (4, 10):
        tl, tq = bench_lattice(nm)
        print(f"lattice n_max={nm}: LSL (pre-windowed) {tl:.1f} us/sample, covariance QR {tq:.1f} us/sample")
