"""The measures of the integrator core (fmu/c/rosenbrock.h, issue 22 item 1), against a baseline.

1. The bare CS step: plant_integrate of the CS FMU of this tree (bench/solver_harness.py, no FMI
   layer) against that of a baseline CS FMU of the same method (e.g. built at another commit with
   ``build_fmu(2, "cs", solver=..., out=...)``), interleaved in this process, best of the
   repetitions, over the 600-step and 1100-sine cases of tests/test_fmu_accuracy.py; with
   whether the two trajectories are bit for bit the same.
2. The ME integrator's fine step (fmu.me.MeIntegrator.run, ROS34PW2 with Jacobian reuse 20, as
   the loader uses it) on the built-in FMI 3 ME FMU, the input held over 100 fine steps as at the
   91 Hz controller rate: this tree's driver against the one of a baseline source tree (its
   fmu/me.py and fmu/c, e.g. ``git archive`` of another commit), on this tree's FMU and, when
   BASELINE_DIR has it, on base_me3.fmu; interleaved in this process, thread CPU time.
3. The real-time factor of paper-fig7 on the built-in FMI 3 ME FMU over that on the CS FMU
   (bench/bench_goals.py row 3, issue 24's goal >= 0.8), both in this process.

Run: .venv/bin/python bench/bench_integrator.py [BASELINE_DIR] [--tree BASELINE_TREE] [--reps N]
     BASELINE_DIR holds base_cs2_<solver>.fmu for the methods to compare and base_me3.fmu
     (without it only row 3).
Prints figures; asserts nothing.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "tests"))

CASES = [(600, "step", 2.0), (1100, "sine", 2.0)]


def bare_step(baseline: Path, solver: str, reps: int) -> str:
    """Row 1 for one method: us per fine step of this tree and of the baseline, their ratio."""
    import fmu_fixtures as F
    from solver_harness import SolverHarness, plant_parameter_vector

    from fmu.build import build_fmu

    p = plant_parameter_vector(F.params())
    new, old = SolverHarness(build_fmu(2, "cs", solver=solver)), SolverHarness(baseline)
    tn = to = 0.0
    n, same = 0, True
    for case in CASES:
        _t, u, _ref = F.reference(*case)
        tr = F.trim(case[0])
        x0 = [tr.x_si[s] for s in F.model().state_names]
        same &= bool(np.array_equal(new.run(u, x0, p, F.H).Y, old.run(u, x0, p, F.H).Y))
        a, b = [], []
        for _ in range(reps):
            a.append(new.run(u, x0, p, F.H, outputs=False).seconds)
            b.append(old.run(u, x0, p, F.H, outputs=False).seconds)
        tn, to, n = tn + min(a), to + min(b), n + len(u)
    return (f"bare CS step {solver:8s}: this tree {tn / n * 1e6:6.3f} us/fine step, baseline {to / n * 1e6:6.3f} us: "
            f"{tn / to:5.3f} x; trajectories {'bit-identical' if same else 'differ'}")


def me_driver_step(tree: Path | None, base_fmu: Path | None, reps: int) -> list[str]:
    """Row 2: us per fine step of the ME integrator, this tree's driver (and FMU) against the baseline's."""
    import importlib.util
    import time

    import bench_me as B

    import fmu.me as this_me
    from fmu.build import build_fmu
    from models.parameters import ParameterSet
    from models.plant import build_plant
    from models.trim import find_trim

    params = ParameterSet.paper()
    model = build_plant(params.options)
    tr = find_trim(params["beta_mid_counts"], params, model)
    start = {f"{s}_start": tr.x_si[s] for s in model.state_names}
    u = B.inputs(tr.u, int(round(2.0 / B.H)))
    u = np.repeat(u[::100], 100)[: len(u)]
    drivers = {"this tree's driver": this_me}
    if tree is not None:
        spec = importlib.util.spec_from_file_location("fmu.me_baseline", Path(tree) / "fmu" / "me.py")
        drivers["baseline driver"] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(drivers["baseline driver"])
    fmus = {"this tree's FMU": build_fmu(3, "me")}
    if base_fmu is not None and base_fmu.exists():
        fmus["baseline FMU"] = base_fmu
    best = {}
    clock, B.time.perf_counter = B.time.perf_counter, time.thread_time   # bench_me_c times with perf_counter
    try:
        for _ in range(reps):
            for dn, mod in drivers.items():
                for fn, path in fmus.items():
                    B.MeIntegrator = mod.MeIntegrator
                    el = B.bench_me_c(path, start, u, method="ros34pw2", jacobian_reuse=20)[0]
                    best[dn, fn] = min(best.get((dn, fn), np.inf), el)
    finally:
        B.time.perf_counter, B.MeIntegrator = clock, this_me.MeIntegrator
    ref = best["this tree's driver", "this tree's FMU"]
    return [f"ME fine step (ROS34PW2, J reuse 20), {dn} on {fn}: {t * 1e6:6.3f} us (CPU) = {t / ref:5.3f} x this tree's"
            for (dn, fn), t in best.items()]


def me_over_cs(reps: int) -> str:
    """Row 2: bench_goals' row 3 (real-time factor on the ME FMU over that on the CS FMU)."""
    import bench_goals as g

    r, rw, txt = g.rtf_ratio(reps, g._load("paper-fig7", {"plant.fmi_version": 3, "plant.fmu_kind": "me"}),
                             g._load("paper-fig7"))
    return f"paper-fig7 real-time factor ME / CS: {r:.3f} on CPU time ({rw:.3f} on wall; goal >= 0.8): {txt}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("baseline", nargs="?", help="folder with base_cs2_<solver>.fmu and base_me3.fmu")
    ap.add_argument("--tree", help="baseline source tree (its fmu/me.py and fmu/c) for the ME driver row")
    ap.add_argument("--reps", type=int, default=7)
    a = ap.parse_args(argv)
    if a.baseline:
        for f in sorted(Path(a.baseline).glob("base_cs2_*.fmu")):
            print(bare_step(f, f.stem.removeprefix("base_cs2_"), a.reps), flush=True)
    if a.baseline or a.tree:
        base_fmu = Path(a.baseline) / "base_me3.fmu" if a.baseline else None
        for line in me_driver_step(Path(a.tree) if a.tree else None, base_fmu, 2 * a.reps):
            print(line, flush=True)
    print(me_over_cs(max(1, a.reps - 2)))


if __name__ == "__main__":
    main()
