"""Microseconds per RLS update (eq. 16-17) called from Python, ``RLS(n).update(phi, y)``, for
n = 2, 3, 4, 8, against a baseline measured in the same process: one numpy matvec of the same
``(2n+1) x 2n`` size (``np.dot(Z, phi, out=g)``), so that the ratio is robust to machine load and
comparable between two versions of the code.

Run: ``.venv/bin/python bench/bench_rls.py``
"""
import timeit

import numpy as np

from controller.rls import RLS


def bench(n, number=20000, repeat=7):
    rng = np.random.default_rng(n)
    rls = RLS(n, forgetting=1.0)  # no wind-up over the 140000 updates
    phi = rng.standard_normal(2 * n)
    ys = rng.standard_normal(number + 16).tolist()
    state = {"k": 0}

    def one():
        k = state["k"]
        rls.update(phi, ys[k])
        state["k"] = k + 1

    def runs():
        state["k"] = 0
        return timeit.timeit(one, number=number)

    t = min(runs() for _ in range(repeat)) / number * 1e6
    Z, g = np.zeros((2 * n + 1, 2 * n)), np.zeros(2 * n + 1)
    tb = min(timeit.repeat(lambda: np.dot(Z, phi, out=g), number=number, repeat=repeat)) / number * 1e6
    return t, tb


if __name__ == "__main__":
    print(f"{'n':>2}  {'RLS.update [us]':>16}  {'np.dot baseline [us]':>21}  {'ratio':>6}")
    for n in (2, 3, 4, 8):
        t, tb = bench(n)
        print(f"{n:>2}  {t:>16.2f}  {tb:>21.2f}  {t / tb:>6.2f}")
