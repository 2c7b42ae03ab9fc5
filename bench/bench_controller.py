"""Microseconds per 91 Hz controller update (RLS eq. 16-17 + Diophantine eq. 20 + compensator
eq. 12) of :class:`controller.AdaptivePolePlacement`, for n = 2, 3, 4, with np.linalg.solve of the
same 2n x 2n size in the same process as a baseline.

Run: ``.venv/bin/python bench/bench_controller.py``
"""
import math
import timeit

import numpy as np

from controller import AdaptiveConfig, AdaptivePolePlacement


def bench(n, number=20000):
    rng = np.random.default_rng(0)
    theta0 = np.r_[np.poly(rng.uniform(0.2, 0.9, n))[1:], rng.uniform(0.05, 0.2, n)]
    ctrl = AdaptivePolePlacement(AdaptiveConfig(n=n, switch_time=0.0, forgetting=0.99,
                                                theta0=tuple(theta0))).setup()
    ys = rng.standard_normal(number + 10)
    state = {"k": 0}

    def one():
        k = state["k"]
        ctrl.step(1.0, ys[k], 0.0)
        state["k"] = k + 1

    for _ in range(10):
        one()
    t = min(timeit.repeat(one, number=number // 4, repeat=4)) / (number // 4) * 1e6
    M = np.eye(2 * n) + 0.1 * rng.standard_normal((2 * n, 2 * n))
    v = rng.standard_normal(2 * n)
    tb = min(timeit.repeat(lambda: np.linalg.solve(M, v), number=5000, repeat=4)) / 5000 * 1e6
    return t, tb, ctrl.status


if __name__ == "__main__":
    print(f"{'n':>2}  {'update [us]':>12}  {'np.linalg.solve [us]':>21}  {'ratio':>6}  budget 20 us")
    for n in (2, 3, 4):
        t, tb, st = bench(n)
        print(f"{n:>2}  {t:>12.1f}  {tb:>21.2f}  {t / tb:>6.1f}  "
              f"(updates {st['n_updates']}, fallbacks {st['n_fallbacks']})")
