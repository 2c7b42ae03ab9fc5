"""`pneumo run paper-fig7` as a whole process (issue 15's goal: at most 2.0 s with its plots).

Prints, from the same session:
* the wall time (what bench/bench_goals.py's row 1 takes: the time the user waits) and the CPU
  time (user + system, of the child and its children: the plot process included) of the whole
  command (a fresh interpreter each time, `.pyc` caches warm), best and median of REPS runs,
  against the baseline of a bare interpreter that imports numpy;
* the timeline of one run (wall clock from the command's start, best run of 3): the command's
  steps and its plot process's (cosim/plot_worker.py: started, imports done, frames received,
  built and drawn, figures received, each written, answered), which shows what is on the
  critical path, to the command's wait for its plot process's end (``PlotWorker.close``); and
  the end of the best of 3 with the plot process a fresh interpreter instead
  of a fork of the command (PNEUMO_PLOT_FORK=0);
* where the CPU time of one run goes, measured inside one process with the figures drawn there
  (as the Python API does): imports, scenario and plant setup, the simulation, results.csv and the
  offline analysis, the matplotlib import, the two figures.

Run: .venv/bin/python bench/bench_process.py     (prints figures; asserts nothing)
"""
from __future__ import annotations

import json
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


_TIMELINE = r"""
import time
T0 = time.time()
import json
import sys
import gc
from pneumo_cli import GC_THRESHOLD, cli
gc.set_threshold(*GC_THRESHOLD)  # as in the command
import cosim.plot_worker as pw
marks, workers = {}, []
_start, _submit, _result = pw.PlotWorker.start.__func__, pw.PlotWorker.submit, pw._FromWorker.result
_close = pw.PlotWorker.close
def start(cls):
    marks["plot process started"] = time.time()
    workers.append(_start(cls))
    return workers[-1]
def submit(self, jobs):
    marks.setdefault("simulation done: figures handed over", time.time())
    return _submit(self, jobs)
def result(self):
    marks.setdefault("results.csv, summary.json written: waits", time.time())
    names = _result(self)
    marks.setdefault("figures answered", time.time())
    return names
def close(self):
    marks.setdefault("plot process closed: waits for its end", time.time())
    _close(self)
    marks.setdefault("plot process ended", time.time())
pw.PlotWorker.start, pw.PlotWorker.submit, pw._FromWorker.result = classmethod(start), submit, result
pw.PlotWorker.close = close
for name in cli.ONE_THREAD:  # as cli.script does
    __import__("os").environ.setdefault(name, "1")
__import__("os").environ.setdefault(*cli.NO_PYDANTIC_PLUGINS)
cli.main(sys.argv[1:])
marks["command returned"] = time.time()
child = workers[0].times[-1] if workers and workers[0].times else {}  # the last answer's: every mark
marks.update({"plot process: " + k: v for k, v in child.items() if k != "seq"})
print(json.dumps({k: v - T0 for k, v in marks.items()}))
"""


def timeline(out: Path, env) -> dict:
    """The best (shortest) of 3 timelines of one run, {step: seconds from the command's start}."""
    best = None
    for _ in range(3):
        r = subprocess.run([sys.executable, "-c", _TIMELINE, "run", "paper-fig7", "--out", str(out), "--no-progress"],
                           check=True, capture_output=True, text=True, cwd=ROOT, env=env)
        t = json.loads(r.stdout.strip().splitlines()[-1])
        if best is None or t["command returned"] < best["command returned"]:
            best = t
    return best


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
        line = timeline(out, env)
        fresh = timeline(out, dict(env, PNEUMO_PLOT_FORK="0"))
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
    print(f"pneumo run paper-fig7 (whole process, {REPS} runs): wall best {w:.2f} s, median {med:.2f} s; "
          f"CPU best {wc:.2f} s, median {statistics.median(x[1] for x in runs):.2f} s "
          f"(issue 15's goal wall <= 2.0 s: {'met' if w <= 2.0 else 'not met'} at best, "
          f"{'met' if med <= 2.0 else 'not met'} at median)")
    print(f"  baseline: interpreter + numpy import wall {b:.2f} s, CPU {bc:.2f} s -> the command takes "
          f"{w / b:.1f}x the baseline in wall time (issue 24's goal: <= 6), {wc / bc:.1f}x in CPU")
    print("  timeline of one run (wall, s from the command's start; best of 3):")
    for step, t in sorted(line.items(), key=lambda kv: kv[1]):
        print(f"    {t:6.3f}  {step}")
    print(f"  the same with the plot process a fresh interpreter, not a fork (PNEUMO_PLOT_FORK=0): command returned "
          f"{fresh['command returned']:.3f} s (fork: {line['command returned']:.3f} s); plot process ready "
          f"{fresh.get('plot process: ready', float('nan')):.3f} s (fork: {line.get('plot process: ready', float('nan')):.3f} s)")
    best = [min(p[i] for p in phases) for i in range(6)]
    names = ["imports", "setup (scenario, FMU, controller)", "simulation (20 s simulated)",
             "results.csv + offline analysis", "matplotlib import", "two figures"]
    print("  one run inside a process, figures drawn there (the Python API), CPU time (best of 3):")
    for n, v in zip(names, best):
        print(f"    {n:36s} {v:6.3f} s")
    print(f"    {'sum':36s} {sum(best):6.3f} s; simulation {20.0 / best[2]:.0f}x real time")


if __name__ == "__main__":
    main()
