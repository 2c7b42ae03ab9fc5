"""`pneumo run paper-fig7` as a whole process (issue 15's goal: at most 2.0 s with its plots).

Prints, from the same session:
* the CPU time (user + system, of the child and its children: what bench/bench_goals.py's row 1
  takes, less disturbed by a loaded machine than wall time) and the wall time of the whole command
  (a fresh interpreter each time, `.pyc` caches warm), best and median of REPS runs, against the
  baseline of a bare interpreter that imports numpy;
* where the CPU time of one run goes, measured inside one process: imports, scenario and plant
  setup, the simulation, results.csv and the offline analysis, the matplotlib import, the two figures.

Run: .venv/bin/python bench/bench_process.py     (prints figures; asserts nothing)
"""
from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REPS = 7
PNEUMO = [sys.executable, "-m", "pneumo_cli.cli"]

_PHASES = r"""
import gc
import time
from pneumo_cli import GC_THRESHOLD
gc.set_threshold(*GC_THRESHOLD)  # as in the command
t0 = time.process_time()
from pathlib import Path
import cosim
from cosim.api import load_scenario
from cosim.master import Master
from cosim.result import Result
from cosim.result_files import write_plots
from cosim.runner import offline_analysis
t1 = time.process_time()
run = Master(load_scenario("paper-fig7")).setup()
t2 = time.process_time()
run = run.run()
t3 = time.process_time()
out = Path(OUT)
Result(run).recorder.write_csv(out / "results.csv")
run = run.replace(offline=offline_analysis(run))
t4 = time.process_time()
import matplotlib.figure  # noqa: F401
t5 = time.process_time()
write_plots(run, out)
t6 = time.process_time()
print(t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5)
"""


def _wall(cmd, env) -> tuple[float, float]:
    """(wall, CPU) seconds of the command (CPU: user + system of it and its children)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT, env=env)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main():
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # a user's interpreter keeps its .pyc caches
    with tempfile.TemporaryDirectory(prefix="pneumo_bench_") as tmp:
        out = Path(tmp) / "run"
        cmd = PNEUMO + ["run", "paper-fig7", "--out", str(out), "--no-progress"]
        _wall(cmd, env)  # warm: compiled kernels, FMU cache, .pyc files
        base = [_wall([sys.executable, "-c", "import numpy"], env) for _ in range(REPS)]
        runs = [_wall(cmd, env) for _ in range(REPS)]
        (Path(tmp) / "ph").mkdir()
        code = _PHASES.replace("OUT", repr(str(Path(tmp) / "ph")))
        phases = []
        for _ in range(3):
            r = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=ROOT,
                               env=env)
            phases.append([float(x) for x in r.stdout.split()[-6:]])
    b, w = min(x[0] for x in base), min(x[0] for x in runs)
    bc, wc = min(x[1] for x in base), min(x[1] for x in runs)
    med = statistics.median(x[0] for x in runs)
    print(f"pneumo run paper-fig7 (whole process, {REPS} runs): CPU best {wc:.2f} s, median "
          f"{statistics.median(x[1] for x in runs):.2f} s; wall best {w:.2f} s, median {med:.2f} s "
          f"(issue 15's goal wall <= 2.0 s: {'met' if w <= 2.0 else 'not met'} at best, "
          f"{'met' if med <= 2.0 else 'not met'} at median)")
    print(f"  baseline: interpreter + numpy import CPU {bc:.2f} s, wall {b:.2f} s -> the command costs "
          f"{wc / bc:.1f}x the baseline in CPU (issue 24's goal: <= 6), {w / b:.1f}x in wall time")
    best = [min(p[i] for p in phases) for i in range(6)]
    names = ["imports", "setup (scenario, FMU, controller)", "simulation (20 s simulated)",
             "results.csv + offline analysis", "matplotlib import", "two figures"]
    print("  one run inside a process, CPU time (best of 3):")
    for n, v in zip(names, best):
        print(f"    {n:36s} {v:6.3f} s")
    print(f"    {'sum':36s} {sum(best):6.3f} s; simulation {20.0 / best[2]:.0f}x real time")


if __name__ == "__main__":
    main()
