"""Microseconds per estimator update (order 3) for every estimator of
:data:`controller.estimators.ESTIMATORS`, with the paper's RLS (compiled kernel) in the same
process as the baseline: the ratio column is robust to machine load (issue 24 wants the
recommended one near RLS speed).

Data: 20 s of the exact section-5 plant (J_hat 1.608e-4, tau 14.3 ms) in the lead loop behind the
1-count encoder (:func:`cosim.estimator_study.run_case` regressors replayed).

Run: ``.venv/bin/python bench/bench_estimators.py``
"""
import math
import timeit

import numpy as np

from controller.arma import ArmaRegressor
from controller.estimators import ESTIMATORS, make_estimator
from controller.lead import design_lead
from cosim.estimator_study import default_forgetting

TS = 1.0 / 91.0


def data(seconds=20.0):
    from cosim.estimator_study import truth

    Ad, Bd, Cd, _, _, J, tau = truth("section5")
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


def bench(name, rows, repeat=3):
    def run():
        est = make_estimator(name, 3, TS, forgetting=default_forgetting(name))
        m = getattr(est, "reference_lags", 0)
        for phi, y, z in rows:
            est.update(phi, y, z) if m else est.update(phi, y)
    return min(timeit.repeat(run, number=1, repeat=repeat)) / len(rows) * 1e6


if __name__ == "__main__":
    rows = data()
    base = bench("rls", rows)
    print(f"{'estimator':14s} {'us/update':>10s} {'x RLS':>7s}")
    for name in ESTIMATORS:
        t = base if name == "rls" else bench(name, rows)
        print(f"{name:14s} {t:10.1f} {t / base:7.1f}")
