"""A 40-case sweep on 1 and on 2 local Dask workers: parallel efficiency T1 / (2 T2).

Each case is paper-fig7 (20 s simulated) over a grid of nominal angle and forgetting factor. The
total wall time includes starting the local cluster and importing the packages in each worker;
the case phase (first case started to last case finished, from the case records) excludes it.
Prints figures; asserts nothing.
"""
import tempfile
import time

import numpy as np


def _plain_cases(n):
    """n paper-fig7 cases in this process, no Dask (the hardware baseline)."""
    import warnings

    from cosim.master import Master
    from cosim.scenario import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario("paper-fig7")
    Master(sc).setup().run()  # warm-up: imports, builds, kernel
    t0 = time.perf_counter()
    for i in range(n):
        sc.reference.nominal = 300.0 + 10 * i
        Master(sc).setup().run()
    return time.perf_counter() - t0


def hardware_efficiency(n=10):
    """Two plain processes doing the same work at once vs one: what the machine itself allows."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    with ctx.Pool(1) as p:
        t1 = p.map(_plain_cases, [n])[0]
    with ctx.Pool(2) as p:
        t2 = max(p.map(_plain_cases, [n, n]))
    return t1 / t2


def main(n_cases=40, duration=20.0):
    from cosim.sweeps import parse_sweep, run_sweep

    betas = np.linspace(250, 950, n_cases // 2).round().tolist()
    doc = {"scenario": "paper-fig7", "base": {"duration": duration, "outputs.plots": False},
           "grid": {"reference.nominal": betas, "controller.forgetting": [0.97, 0.99]}}
    sweep = parse_sweep(doc)
    # warm the FMU build cache so neither run pays for compilation
    from fmu.build import build_fmu

    build_fmu(2, "cs")
    import json
    from pathlib import Path

    times, phase = {}, {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = run_sweep(sweep, d, workers=workers, progress=False)
            times[workers] = time.perf_counter() - t0
            rows = [json.loads(p.read_text()) for p in Path(d, "cases").glob("*.json")]
            phase[workers] = max(r["finished_at"] for r in rows) - min(r["started_at"] for r in rows)
            print(f"{workers} worker(s): {res['cases']} cases in {times[workers]:.1f} s "
                  f"(case phase {phase[workers]:.1f} s), {res['failed']} failed")
    print(f"speed-up {times[1] / times[2]:.2f} on 2 workers, efficiency {100 * times[1] / (2 * times[2]):.0f} % "
          f"(case phase: {100 * phase[1] / (2 * phase[2]):.0f} %)")
    hw = hardware_efficiency()
    print(f"baseline: two plain processes running the same cases without Dask reach {100 * hw:.0f} % "
          f"on this machine; the sweep's case phase reaches {phase[1] / (2 * phase[2]) / hw:.2f} x that "
          "(timings on a shared VM vary from run to run)")


if __name__ == "__main__":
    main()
