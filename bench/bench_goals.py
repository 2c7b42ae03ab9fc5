"""The speed goals of issue 24 in one run: each ratio measured side by side, its goal, met or not.

Rows (each a ratio of two things timed in the same run, interleaved, best of the repetitions).
Row 1 is a ratio of wall times: what it measures is the time a user waits for the command, and
``pneumo run`` draws its figures in a second process on the second core while it simulates and
writes its results (cosim/plot_worker.py): that is less waiting for more CPU, which a CPU-time
ratio would count against it. Its CPU-time ratio (the command and its children) is printed in the
"measured" column. The other rows are ratios of CPU time (of the thread for in-process runs, of
the child for whole processes), which a shared, loaded machine disturbs far less than wall time;
their wall-time ratio is printed next to it (on an idle machine the two agree, these runs being
single-threaded).

1. ``pneumo run paper-fig7`` as a whole process / ``python -c "import numpy"``, wall   goal <= 6
2. real-time factor of paper-order3-robust (the recommended estimator) / of paper-fig7 (RLS),
   both in this process                                                         goal >= 0.5
3. real-time factor of paper-fig7 on the built-in FMI 3 ME FMU / on the CS FMU   goal >= 0.8
4. paper-fig7 in this process (Master.run) / the loop an FMPy user writes on the same FMU
   (FMU2Slave setReal/doStep/getReal at 9.1 kHz, a PD at 91 Hz), per simulated second
                                                                                goal <= 0.15
5. wall / CPU time of the commands of ``make demo`` and ``make test`` (run with ``--slow``: they
   take minutes; CPU time of the process and its children)                     goal <= 0.65

Run: .venv/bin/python bench/bench_goals.py [--slow] [--reps N]     (prints a table; asserts nothing)
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

H = 1.0 / 9100.0


def _env():
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # a user's interpreter keeps its .pyc caches
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    return env


def _child(cmd, env, check=True) -> tuple[float, float]:
    """(wall, CPU) seconds of a child process (CPU: user + system of it and its children)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, cwd=ROOT, env=env)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if check and res.returncode != 0:
        raise SystemExit(f"bench_goals: '{' '.join(map(str, cmd))}' failed (exit {res.returncode}):\n"
                         f"{res.stderr.decode(errors='replace')[-2000:]}")
    _child.returncode = res.returncode
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _ratio(a: list, b: list, what: str):
    """Ratio of the best CPU times of a and b (lists of (wall, cpu)), and a text with the walls."""
    wa, ca = min(x[0] for x in a), min(x[1] for x in a)
    wb, cb = min(x[0] for x in b), min(x[1] for x in b)
    return ca / cb, wa / wb, what.format(wa=wa, wb=wb, ca=ca, cb=cb)


def process_ratio(reps: int):
    """Row 1: the whole command against the numpy-import baseline: (wall ratio, CPU ratio, text)."""
    env = _env()
    with tempfile.TemporaryDirectory(prefix="pneumo_goals_") as tmp:
        cmd = [sys.executable, "-m", "pneumo_cli.cli", "run", "paper-fig7", "--out", str(Path(tmp) / "run"),
               "--no-progress"]
        _child(cmd, env)  # warm: compiled kernels, FMU cache, .pyc files
        base, runs = [], []
        for _ in range(reps):
            base.append(_child([sys.executable, "-c", "import numpy"], env))
            runs.append(_child(cmd, env))
    cpu, wall, txt = _ratio(runs, base, "wall {wa:.2f} s / {wb:.2f} s; CPU {ca:.2f} s / {cb:.2f} s")
    return wall, cpu, f"{txt} = {cpu:.2f}"


def _master_time(sc) -> tuple[float, float]:
    """(wall, thread CPU) seconds of Master.run of ``sc`` (setup excluded)."""
    from cosim.master import Master

    m = Master(sc).setup()
    t, c = time.perf_counter(), time.thread_time()
    m.run()
    return time.perf_counter() - t, time.thread_time() - c


def _load(name, overrides=None):
    from cosim.api import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_scenario(name, overrides)


def rtf_ratio(reps: int, a, b):
    """Real-time factor of scenario a over that of b, best run of each, interleaved."""
    _master_time(a), _master_time(b)  # warm: compiled kernels, FMU builds, first-call caches
    ta, tb = [], []
    for _ in range(reps):
        ta.append(tuple(x / a.duration for x in _master_time(a)))
        tb.append(tuple(x / b.duration for x in _master_time(b)))
    r, rw, txt = _ratio(tb, ta, "{cb:.4f} / {ca:.4f}")   # real-time factors: b's time over a's
    ca, cb = min(x[1] for x in ta), min(x[1] for x in tb)
    wa, wb = min(x[0] for x in ta), min(x[0] for x in tb)
    return r, rw, f"{1 / ca:.1f}x / {1 / cb:.1f}x real time on CPU time ({1 / wa:.1f}x / {1 / wb:.1f}x on wall)"


def fmpy_user_loop(seconds: float, start: dict, u_trim: float, beta0: float) -> tuple[float, float]:
    """Wall time of ``seconds`` simulated in the loop an FMPy user writes around the built-in CS FMU:
    setReal/doStep/getReal at every 1/9100 s step, a PD on beta every 100 steps (91 Hz)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from fmu.build import build_fmu

    path = str(build_fmu(2, "cs"))
    md = read_model_description(path)
    d = extract(path)
    try:
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="user")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vr[k] for k in start], list(start.values()))
        fmu.exitInitializationMode()
        uvr, yvr = [vr["u_valve"]], [vr["beta"], vr["dp"]]
        kp, kd = 20.0, 0.5          # V/rad, V s/rad: a gentle PD about the trim
        n = int(round(seconds / H))
        t, u, e_old = 0.0, u_trim, 0.0
        t0, c0 = time.perf_counter(), time.thread_time()
        for k in range(n):
            if k % 100 == 0:
                beta, _dp = fmu.getReal(yvr)
                ref = beta0 + 0.05 * ((k // 9100) % 2)
                e = ref - beta
                u = min(10.0, max(-10.0, u_trim + kp * e + kd * (e - e_old) * 91.0))
                e_old = e
            fmu.setReal(uvr, [u])
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            t += H
            fmu.getReal(yvr)
        wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(d, ignore_errors=True)
    return wall, cpu


def inprocess_vs_fmpy(reps: int):
    """Row 4: paper-fig7's Master.run wall per simulated second over the FMPy loop's."""
    from cosim.master import Master

    sc = _load("paper-fig7")
    m = Master(sc).setup()
    start, u_trim, beta0 = dict(m.start_values), float(m.trim.u), float(m.trim.x_si["beta"])
    m.run()  # warm (and closes its plant)
    user_s = 4.0   # the FMPy loop is slow: 4 s simulated of it against the whole 20 s run
    tm, tu = [], []
    for _ in range(reps):
        tm.append(tuple(x / sc.duration for x in _master_time(sc)))
        tu.append(tuple(x / user_s for x in fmpy_user_loop(user_s, start, u_trim, beta0)))
    return _ratio(tm, tu, "CPU {ca:.4f} / {cb:.4f} s per simulated s (wall {wa:.4f} / {wb:.4f})")


def wall_cpu(cmd, check=True) -> tuple[float, float]:
    return _child(cmd, _env(), check)


def make_rows():
    """Row 5: the commands of ``make demo`` and ``make test`` (without the venv step)."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="pneumo_goals_demo_") as tmp:
        w, c = wall_cpu([sys.executable, "-m", "pneumo_cli.cli", "demo", "--out", str(Path(tmp) / "results")])
    rows.append(("make demo: wall / CPU time", w / c, "<=", 0.65, f"{w:.0f} s / {c:.0f} s", None))
    ruff = shutil.which("ruff", path=str(Path(sys.executable).parent)) or "ruff"
    w1, c1 = wall_cpu([ruff, "check", "."], check=False)
    w2, c2 = wall_cpu([sys.executable, "-m", "pytest", "-q", "-n", "auto", "--dist", "loadfile", "-p",
                       "no:cacheprovider"], check=False)
    failed = "" if _child.returncode == 0 else f" (pytest exit {_child.returncode}: failures, see make test)"
    w, c = w1 + w2, c1 + c2
    rows.append(("make test: wall / CPU time", w / c, "<=", 0.65, f"{w:.0f} s / {c:.0f} s{failed}", None))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slow", action="store_true", help="also time the commands of make demo and make test")
    ap.add_argument("--reps", type=int, default=3, help="repetitions of each measurement (best taken)")
    a = ap.parse_args(argv)
    reps = max(1, a.reps)
    rows = []
    rw, _rc, txt = process_ratio(reps + 2)
    rows.append(("pneumo run paper-fig7 / python -c 'import numpy' (wall time)", rw, "<=", 6.0, txt, None))
    r, rw, txt = rtf_ratio(max(1, reps - 1), _load("paper-order3-robust"), _load("paper-fig7"))
    rows.append(("real-time factor paper-order3-robust / paper-fig7", r, ">=", 0.5, txt, rw))
    r, rw, txt = rtf_ratio(reps + 2, _load("paper-fig7", {"plant.fmi_version": 3, "plant.fmu_kind": "me"}),
                           _load("paper-fig7"))
    rows.append(("real-time factor paper-fig7 on the ME FMU / on the CS FMU", r, ">=", 0.8, txt, rw))
    r, rw, txt = inprocess_vs_fmpy(reps)
    rows.append(("paper-fig7 in-process / an FMPy user's loop (same FMU)", r, "<=", 0.15, txt, rw))
    if a.slow:
        rows += make_rows()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\nspeed goals (issue 24): ratios measured side by side in this run; load average {load:.1f} "
          f"on {os.cpu_count()} cores")
    print(f"{'measure':60s} {'ratio':>7s} {'goal':>8s}  {'':7s} {'wall':>5s}  measured")
    for name, r, op, goal, txt, rw in rows:
        met = r <= goal if op == "<=" else r >= goal
        wall = "" if rw is None else f"{rw:5.2f}"
        print(f"{name:60s} {r:7.2f} {op + ' ' + format(goal, 'g'):>8s}  {'met' if met else 'not met':7s} "
              f"{wall:>5s}  {txt}")
    if not a.slow:
        print(f"{'make demo / make test: wall / CPU time':60s} {'-':>7s} {'<= 0.65':>8s}  {'':7s} "
              "not run (bench/bench_goals.py --slow: takes minutes)")


if __name__ == "__main__":
    main()
