"""A 40-case sweep on 1 and on 2 local Dask workers: parallel efficiency T1 / (2 T2).

Each case is paper-fig7 shortened to 4 s over a grid of nominal angle and forgetting factor.
Prints figures; asserts nothing.
"""
import tempfile
import time

import numpy as np


def main(n_cases=40, duration=4.0):
    from cosim.sweep import parse_sweep, run_sweep

    betas = np.linspace(250, 950, n_cases // 2).round().tolist()
    doc = {"scenario": "paper-fig7", "base": {"duration": duration, "outputs.plots": False},
           "grid": {"reference.nominal": betas, "controller.forgetting": [0.97, 0.99]}}
    sweep = parse_sweep(doc)
    # warm the FMU build cache so neither run pays for compilation
    from fmu.build import build_fmu

    build_fmu(2, "cs")
    times = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = run_sweep(sweep, d, workers=workers, progress=False)
            times[workers] = time.perf_counter() - t0
            print(f"{workers} worker(s): {res['cases']} cases in {times[workers]:.1f} s, {res['failed']} failed")
    eff = times[1] / (2 * times[2])
    print(f"speed-up {times[1] / times[2]:.2f} on 2 workers, efficiency {100 * eff:.0f} %")


if __name__ == "__main__":
    main()
