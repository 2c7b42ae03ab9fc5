"""Cost per fine step (h = 1/9100 s) of each integration method of the CS FMU, as ratios against
baselines measured in the same process, with the step-size statistics and the accuracy.

For every method of fmu.build.SOLVERS (the default first, today's RODAS4 as the baseline):
* the bare integrator (bench/solver_harness.py: plant_integrate on the FMU's own sources, no
  FMI layer) over the 600-step and 1100-sine cases of tests/test_fmu_accuracy.py, with the
  accepted/rejected internal steps, evaluations of f and df/dz and factorisations per fine step
  and the worst relative output error against the tight CasADi reference;
* the FMI 2.0 CS FMU through FmuPlant.bind().step (doStep + reading beta and dp), as the master
  uses it;
* the bare CasADi f evaluation (plant_f through the harness: one f per step) as a floor;
* the default method with the pivoted 6x6 LU instead of the block factorisation of the Newton
  matrix (PLANT_BLOCK_LU, fmu/c/plant_solver.c) as the baseline of that change.

Run: .venv/bin/python bench/bench_solver.py     (prints figures; asserts nothing)
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from solver_harness import SolverHarness, plant_parameter_vector  # noqa: E402

from fmu.build import DEFAULT_SOLVER, SOLVERS, build_fmu  # noqa: E402
from fmu.loader import FmuPlant  # noqa: E402
from tests import fmu_fixtures as F  # noqa: E402

CASES = [(600, "step", 2.0), (1100, "sine", 2.0)]
REPS = 5


def bind_cost(path, u, beta):
    tr = F.trim(beta)
    with FmuPlant.open(path) as plant:
        best = np.inf
        for _ in range(3):
            plant.setup(start_values={f"{s}_start": tr.x_si[s] for s in F.model().state_names}) \
                if not plant._initialized else plant.reset(
                    start_values={f"{s}_start": tr.x_si[s] for s in F.model().state_names})
            io = plant.bind(inputs=["u_valve"], outputs=["beta", "dp"])
            t0 = time.perf_counter()
            for x in u:
                io.step(F.H, x)
            best = min(best, (time.perf_counter() - t0) / len(u))
    return best


def main():
    order = [DEFAULT_SOLVER, "rodas4"] + [s for s in SOLVERS if s not in (DEFAULT_SOLVER, "rodas4")]
    p = plant_parameter_vector(F.params())
    names = F.model().output_names
    refs = {c: F.reference(*c) for c in CASES}
    print(f"CS FMU integrators at h = 1/9100 s, rtol = atol = 1e-8 (scaled states); cases {CASES}")
    rows = {}
    for solver in order:
        path = build_fmu(2, "cs", solver=solver)
        hz = SolverHarness(path)
        tot_n, tot_t, worst, stats = 0, 0.0, 0.0, np.zeros(5)
        for c in CASES:
            t, u, Yref = refs[c]
            tr = F.trim(c[0])
            x0 = [tr.x_si[s] for s in F.model().state_names]
            r = hz.run(u, x0, p, F.H, outputs=True)
            err = F.relative_errors(r.Y, Yref, names)
            worst = max(worst, max(err.values()))
            best = min(hz.run(u, x0, p, F.H, outputs=False).seconds for _ in range(REPS))
            tot_n += len(u)
            tot_t += best
            stats += [r.steps, r.rejected, r.f_evals, r.jacobians, r.factorisations]
        t600, u600, _ = refs[CASES[0]]
        rows[solver] = (tot_t / tot_n, worst, stats / tot_n, bind_cost(path, u600, CASES[0][0]))
    # the default method with the general pivoted 6x6 LU in place of the block factorisation
    # (the two interleaved, so that a shared machine's drift hits both alike)
    path = build_fmu(2, "cs", solver=DEFAULT_SOLVER)
    hz_blk, hz_lu = SolverHarness(path), SolverHarness(path, defines=["PLANT_BLOCK_LU=0"])
    blk_t, lu_t, lu_n = 0.0, 0.0, 0
    for c in CASES:
        t, u, _ = refs[c]
        tr = F.trim(c[0])
        x0 = [tr.x_si[s] for s in F.model().state_names]
        tb, tl = [], []
        for _ in range(2 * REPS):
            tb.append(hz_blk.run(u, x0, p, F.H, outputs=False).seconds)
            tl.append(hz_lu.run(u, x0, p, F.H, outputs=False).seconds)
        blk_t, lu_t, lu_n = blk_t + min(tb), lu_t + min(tl), lu_n + len(u)
    base = rows["rodas4"]
    for solver in order:
        per, worst, st, bind = rows[solver]
        print(f"  {solver:8s} bare integrator {per * 1e6:6.3f} us/fine step = {per / base[0]:5.2f} x rodas4"
              f" | FMI2 bind().step {bind * 1e6:6.3f} us = {bind / base[3]:5.2f} x rodas4"
              f" | accepted {st[0]:.3f} rejected {st[1]:.4f} f {st[2]:.2f} df/dz {st[3]:.3f}"
              f" LU {st[4]:.3f} per fine step | worst rel. error {worst:.2e}"
              f"{'  (> 1e-6: fails the accuracy test)' if worst > F.TOL else ''}")
    print(f"  {DEFAULT_SOLVER}, block factorisation of the Newton matrix {blk_t / lu_n * 1e6:.3f} us/fine step "
          f"against the pivoted 6x6 LU (-DPLANT_BLOCK_LU=0) {lu_t / lu_n * 1e6:.3f} us: {blk_t / lu_t:.2f} x")
    print(f"  default: {DEFAULT_SOLVER}; real-time factor of the FMU step alone "
          f"{F.H / rows[DEFAULT_SOLVER][3]:.0f}x (rodas4 {F.H / base[3]:.0f}x)")


if __name__ == "__main__":
    main()
