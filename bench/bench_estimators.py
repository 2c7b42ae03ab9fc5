"""Microseconds per estimator update (order 3) for every estimator of
:data:`controller.estimators.ESTIMATORS`, with the paper's RLS (compiled kernel) in the same
process as the baseline, on CPU time: the ratio column is robust to machine load (issue 24 wants the
recommended one near RLS speed).

Data: 20 s of the exact section-5 plant (J_hat 1.608e-4, tau 14.3 ms) in the lead loop behind the
1-count encoder, replayed; then the same plant with a damping rate a = 8.8 1/s (the built-in
plant's pole at midstroke), where ``pem-damped`` estimates a != 0 and evaluates its damped model
every sample. ``pem`` and ``pem-damped`` are compiled (controller/c/pem.c); the
last row times the Python oracle they are tested against on the same data.

Run: ``.venv/bin/python bench/bench_estimators.py``
"""
import math
import time
import timeit

import numpy as np

from controller.arma import ArmaRegressor
from controller.estimators import ESTIMATORS, make_estimator
from controller.lead import design_lead
from controller.pem import ReferencePEM
from studies.estimator_study import default_forgetting

TS = 1.0 / 91.0


def python_pem(name, n, Ts, forgetting):
    """The Python oracle of the compiled ``pem`` / ``pem-damped`` (controller/pem.py)."""
    return ReferencePEM(n, Ts, forgetting, damping=name == "pem-damped")


def data(seconds=20.0, damping=0.0):
    from scipy.linalg import expm

    from studies.estimator_study import truth

    Ad, Bd, Cd, _, _, J, tau = truth("section5")
    if damping:     # counts'' = v / J - a counts' behind the lag: pem-damped's a != 0 branch
        M = np.zeros((4, 4))
        M[0, 1], M[1, 1], M[1, 2], M[2, 2], M[2, 3] = 1.0, -damping, 1.0 / J, -1.0 / tau, 1.0 / tau
        E = expm(M * TS)
        Ad, Bd, Cd = E[:3, :3], E[:3, 3:], np.array([[1.0, 0.0, 0.0]])
    lead = design_lead(J, tau, TS)
    reg, x, rows = ArmaRegressor(3), np.zeros(3), []
    for k in range(int(seconds / TS)):
        t = k * TS
        yd = 600.0 + 70.0 * math.sin(2 * math.pi * t)
        ym = math.floor(600.3 + float(Cd[0] @ x))
        if k > 0:
            rows.append((reg.phi.copy(), ym, [yd] * 16))
        u = lead.step(ym - yd)
        reg.push(ym, u)
        x = Ad @ x + Bd[:, 0] * u
    return rows


def bench(name, rows, repeat=3, make=make_estimator):
    def run():
        est = make(name, 3, TS, forgetting=default_forgetting(name))
        m = getattr(est, "reference_lags", 0)
        for phi, y, z in rows:
            est.update(phi, y, z) if m else est.update(phi, y)
    # the thread's CPU time: on the shared machine wall time counts the other processes' share too
    return min(timeit.repeat(run, number=1, repeat=repeat, timer=time.thread_time)) / len(rows) * 1e6


if __name__ == "__main__":
    rows = data()
    base = bench("rls", rows)
    print(f"{'estimator':14s} {'us/update':>10s} {'x RLS':>7s}   (section-5 plant)")
    for name in ESTIMATORS:
        t = base if name == "rls" else bench(name, rows)
        print(f"{name:14s} {t:10.1f} {t / base:7.1f}")
    rows = data(damping=8.8)
    base = bench("rls", rows)
    t = bench("pem-damped", rows)
    print(f"{'pem-damped':14s} {t:10.1f} {t / base:7.1f}   (plant with a = 8.8 1/s: the a != 0 branch)")
    t = bench("pem-damped", rows, make=python_pem)
    print(f"{'pem-damped':14s} {t:10.1f} {t / base:7.1f}   (the same, the Python oracle controller.pem.ReferencePEM)")
