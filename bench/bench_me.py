"""Cost per fine step (h = 1/9100 s) of the plant as a Model Exchange FMU with the compiled
integrator of fmu/me.py, against the old CVODE path and the Co-Simulation FMU.

Each figure includes setting the input and reading two outputs (dp, beta) per step:
* me/C loop: fmu.me.MeIntegrator.run (SetFloat64 + pneumo_me_step + GetFloat64 in C), the way the
  master's compiled fine loop would call it; RODAS4 and ROS34PW2 (W-method) with Jacobian reuse,
  the latter also with the step compiled for any state dimension instead of the one for nx = 6
  (``fixed_kernels=False``, fmu/c/me_kernels.h; the same numbers bit for bit);
* me/Python: the same with one MeIntegrator.step call per fine step from Python (raw ctypes set/get);
* the loader's ME path: FmuPlant.open(p, kind="me").bind().step (fmu.me.MeIntegrator from Python);
* the baseline: the integration as it was before the compiled integrator, FMPy's CVODE restarted
  at every fine step with Python callbacks (bench_cvode_restart, the old loader's _MeIntegrator);
* CS FMU (FMI 2): the master's compiled fine loop (cosim/c/fine_loop.c) and FmuPlant.bind().step.
Prints microseconds per step and ratios to the CS fine loop, plus the real-time factor.

The ME / CS ratio of issue 24 (row 3: the ME step within 1.25 times the CS step) is the last
block: both FMUs opened as the master opens them (FmuPlant: the ME one with the loader's method,
ROS34PW2 with Jacobian reuse 20) and driven by the master's compiled fine loop with the same
input, held over 100 fine steps as the controller holds it (91 Hz), in alternating blocks of 1000
fine steps, the least CPU time per block of each. (The rows above give the ME runs an input that
changes at every fine step and the CS loop a constant one, which costs ME the (u, p) terms at
every step: not the master's case.)

Run: .venv/bin/python bench/bench_me.py [seconds]
     .venv/bin/python bench/bench_me.py fig7 BASELINE_ME.fmu [repeats]   (see bench_fig7)
"""
from __future__ import annotations

import ctypes
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi3 import FMU3Model  # noqa: E402

from fmu.build import build_fmu  # noqa: E402
from fmu.loader import FmuPlant  # noqa: E402
from fmu.me import MeIntegrator, is_autonomous  # noqa: E402
from models.parameters import ParameterSet  # noqa: E402
from models.plant import build_plant  # noqa: E402
from models.trim import find_trim  # noqa: E402

H = 1.0 / 9100.0
OUTS = ["dp", "beta"]


def inputs(u0, n):
    t = np.arange(n) * H
    return u0 + 0.5 * np.sin(2 * np.pi * 2.0 * t) + np.where(t > 0.01, 0.2, 0.0)


def _me_instance(path, md, d, start):
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU3Model(guid=md.instantiationToken, unzipDirectory=d, modelIdentifier=md.modelExchange.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate()
    fmu.enterInitializationMode(startTime=0.0)
    fmu.setFloat64([vr[n] for n in start], list(start.values()))
    fmu.exitInitializationMode()
    return fmu, vr


def bench_me_c(path, start, u, **kw):
    md = read_model_description(str(path))
    d = extract(str(path))
    fmu, vr = _me_instance(path, md, d, start)
    me = MeIntegrator(fmu, 3, len(md.derivatives), md.numberOfEventIndicators or 0,
                      autonomous=is_autonomous(path), **kw)
    me.start(0.0)
    t0 = time.perf_counter()
    me.run(0.0, H, u, [vr["u_valve"]], [vr[n] for n in OUTS])
    el = (time.perf_counter() - t0) / len(u)
    st = me.stats
    me.close()
    fmu.terminate()
    fmu.freeInstance()
    return el, st


def bench_me_py(path, start, u, **kw):
    md = read_model_description(str(path))
    d = extract(str(path))
    fmu, vr = _me_instance(path, md, d, start)
    me = MeIntegrator(fmu, 3, len(md.derivatives), md.numberOfEventIndicators or 0,
                      autonomous=is_autonomous(path), **kw)
    me.start(0.0)
    setf, getf = fmu.dll.fmi3SetFloat64, fmu.dll.fmi3GetFloat64
    inst = ctypes.c_void_p(fmu.component)
    uvr = (ctypes.c_uint * 1)(vr["u_valve"])
    yvr = (ctypes.c_uint * 2)(*[vr[n] for n in OUTS])
    ub, yb = (ctypes.c_double * 1)(), (ctypes.c_double * 2)()
    step = me.step
    t = 0.0
    t0 = time.perf_counter()
    for x in u:
        ub[0] = x
        setf(inst, uvr, 1, ub, 1)
        step(t, H)
        t += H
        getf(inst, yvr, 2, yb, 2)
    el = (time.perf_counter() - t0) / len(u)
    me.close()
    fmu.terminate()
    fmu.freeInstance()
    return el


def bench_old_me(path, start, u):
    with FmuPlant.open(path, kind="me") as plant:
        plant.setup(start_values=start)
        io = plant.bind(inputs=["u_valve"], outputs=OUTS)
        t0 = time.perf_counter()
        for x in u:
            io.step(H, x)
        return (time.perf_counter() - t0) / len(u)


def bench_cvode_restart(path, start, u):
    """The old loader's ME path: fmpy.sundials.CVodeSolver re-initialised at every fine step."""
    from ctypes import POINTER, c_double, c_size_t, c_void_p

    from fmpy.sundials import CVodeSolver

    md = read_model_description(str(path))
    d = extract(str(path))
    fmu, vr = _me_instance(path, md, d, start)
    fmu.updateDiscreteStates()
    fmu.enterContinuousTimeMode()
    dll, inst = fmu.dll, c_void_p(fmu.component)
    fns = {}
    for n in ("fmi3GetContinuousStates", "fmi3SetContinuousStates", "fmi3GetContinuousStateDerivatives",
              "fmi3GetNominalsOfContinuousStates", "fmi3GetEventIndicators"):
        f = dll[n]
        f.argtypes = [c_void_p, POINTER(c_double), c_size_t]
        fns[n] = f
    st = dll["fmi3SetTime"]
    st.argtypes = [c_void_p, c_double]
    nx = len(md.derivatives)

    class _NoInput:
        @staticmethod
        def apply(t):
            pass

    solver = CVodeSolver(nx=nx, nz=0, get_x=lambda p, n: fns["fmi3GetContinuousStates"](inst, p, n),
                         set_x=lambda p, n: fns["fmi3SetContinuousStates"](inst, p, n),
                         get_dx=lambda p, n: fns["fmi3GetContinuousStateDerivatives"](inst, p, n),
                         get_z=lambda p, n: None,
                         get_nominals=lambda p, n: fns["fmi3GetNominalsOfContinuousStates"](inst, p, n),
                         set_time=lambda t: st(inst, t), input=_NoInput(), startTime=0.0,
                         relativeTolerance=1e-12, maxNumSteps=1000000)
    uvr = [vr["u_valve"]]
    yvr = [vr[n] for n in OUTS]
    t = 0.0
    t0 = time.perf_counter()
    for x in u:
        fmu.setFloat64(uvr, [float(x)])
        solver.reset(t)
        solver.step(t, t + H)
        st(inst, t + H)
        fmu.getFloat64(yvr)
        t += H
    el = (time.perf_counter() - t0) / len(u)
    fmu.terminate()
    fmu.freeInstance()
    return el


def bench_cs(path, start, u):
    from cosim.fine_loop import native_block

    res = {}
    with FmuPlant.open(path) as plant:
        plant.setup(start_values=start)
        io = plant.bind(inputs=["u_valve"], outputs=OUTS)
        t0 = time.perf_counter()
        for x in u:
            io.step(H, x)
        res["py"] = (time.perf_counter() - t0) / len(u)
        blk = native_block(io)
        if blk is not None:
            n = len(u)
            t0 = time.perf_counter()
            blk.run(n, H, 0, float(u[0]), 0.0, 10.0, 0)   # constant input, as cheap as it gets
            res["c"] = (time.perf_counter() - t0) / n
    return res


def _master_block(path, kind, start, stack):
    """The FMU opened as the master opens it (FmuPlant, u_valve -> dp, beta) and its compiled fine
    loop (cosim.fine_loop), kept open on ``stack`` (contextlib.ExitStack)."""
    from cosim.fine_loop import native_block

    plant = stack.enter_context(FmuPlant.open(path, kind=kind))
    plant.setup(start_values=start)
    blk = native_block(plant.bind(inputs=["u_valve"], outputs=OUTS))
    if blk is None:
        raise SystemExit(f"bench_me: no compiled fine loop for the {kind} FMU {path}")
    blk.configure(H, False, 10.0, 0)
    return blk


def master_ratio(me3, cs2, start, u0, seconds, per=100, block=10):
    """CPU seconds of this thread per fine step of ME and CS in the master's compiled fine loop:
    both FMUs driven side by side with the same input sequence, held over ``per`` fine steps (a
    controller sample), timed in blocks of ``block`` samples, alternating; the least time per
    block of each (CPU time, as bench_goals.py takes it, and short blocks: on a shared, loaded
    machine some blocks of each run undisturbed). Also the final beta [rad] of each."""
    import contextlib

    n = max(block, int(round(seconds / H / per)) // block * block)
    t = np.arange(n) * per * H
    cmds = u0 + 0.5 * np.sin(2 * np.pi * 2.0 * t) + np.where(t > 0.01, 0.2, 0.0)
    best = {"me": float("inf"), "cs": float("inf")}
    with contextlib.ExitStack() as stack:
        blks = {"me": _master_block(me3, "me", start, stack), "cs": _master_block(cs2, "cs", start, stack)}
        for k0 in range(0, n, block):
            for kind, blk in blks.items():
                t0 = time.thread_time()
                for c in cmds[k0:k0 + block]:
                    y = blk.run_period(per, float(c), 0.0)
                best[kind] = min(best[kind], (time.thread_time() - t0) / (block * per))
                if k0 + block >= n:
                    best[kind + "_beta"] = float(y[1])
    return best, {k: best.pop(k + "_beta") for k in ("me", "cs")}, n * per


def main(seconds: float = 2.0):
    params = ParameterSet.paper()
    model = build_plant(params.options)
    beta = params["beta_mid_counts"]
    tr = find_trim(beta, params, model)
    start = {f"{s}_start": tr.x_si[s] for s in model.state_names}
    n = int(round(seconds / H))
    u = inputs(tr.u, n)
    me3, cs2 = build_fmu(3, "me"), build_fmu(2, "cs")

    rows = []
    us = lambda x: x * 1e6  # noqa: E731
    el, st = bench_me_c(me3, start, u)
    rows.append(("ME3 + me_driver RODAS4, C loop", us(el), st))
    el, st = bench_me_c(me3, start, u, method="ros34pw2", jacobian_reuse=20)
    rows.append(("ME3 + me_driver ROS34PW2 (J reuse 20), C loop", us(el), st))
    el, st = bench_me_c(me3, start, u, method="ros34pw2", jacobian_reuse=20, fixed_kernels=False)
    rows.append(("  the same with the generic-size step", us(el), st))
    rows.append(("ME3 + me_driver RODAS4, Python loop", us(bench_me_py(me3, start, u[: n // 4])), None))
    rows.append(("ME3 + me_driver ROS34PW2, Python loop",
                 us(bench_me_py(me3, start, u[: n // 4], method="ros34pw2", jacobian_reuse=20)), None))
    rows.append(("ME3 FmuPlant(kind='me').bind().step (loader)", us(bench_old_me(me3, start, u[:2000])), None))
    rows.append(("baseline: ME3 CVODE restarted per step (old loader)",
                 us(bench_cvode_restart(me3, start, u[:400])), None))
    cs = bench_cs(cs2, start, u)
    if "c" in cs:
        rows.append(("CS2 FMU, compiled fine loop", us(cs["c"]), None))
    rows.append(("CS2 FMU, FmuPlant.bind().step", us(cs["py"]), None))
    ref = us(cs.get("c", cs["py"]))
    print(f"plant cost per fine step h = 1/9100 s ({n} steps, set input + get {len(OUTS)} outputs included)")
    print(f"{'path':50s} {'us/step':>9s} {'x CS(C)':>8s} {'real time':>10s}")
    for name, t, st in rows:
        print(f"{name:50s} {t:9.2f} {t / ref:8.2f} {1e6 * H / t:9.1f}x")
        if st:
            print(f"{'':50s} steps/fine step {st['steps'] / n:.2f}, f evals/fine step "
                  f"{st['derivatives'] / n:.1f}, Jacobians/fine step {st['jacobians'] / n:.2f}, "
                  f"rejected {st['rejected']}")
    base_name, old, _ = next(r for r in rows if r[0].startswith("baseline"))
    best = min(t for name, t, _ in rows if "C loop" in name)
    print(f"speed-up of the best compiled ME path over '{base_name}': {old / best:.1f}x")

    mb, beta, nm = master_ratio(me3, cs2, start, tr.u, 10 * seconds)   # short blocks: cheap, many
    print(f"\nthe master's compiled fine loop, the same input held over 100 fine steps ({nm} steps, "
          f"CPU time, the least of blocks of 1000 steps, alternating):")
    for kind, name in (("me", "ME3 FMU (loader: ROS34PW2, J reuse 20)"), ("cs", "CS2 FMU (ROS4 L-stable)")):
        print(f"{name:50s} {us(mb[kind]):9.2f} {mb[kind] / mb['cs']:8.2f} {H / mb[kind]:9.1f}x")
    print(f"ME / CS per fine step: {mb['me'] / mb['cs']:.3f} (goal <= 1.25, issue 24 row 3); "
          f"final beta ME - CS: {beta['me'] - beta['cs']:.2e} rad")




def bench_fig7(baseline_fmu: str, repeats: int = 2):
    """paper-fig7 (20 s) in the master with the built-in plant as FMI 3.0 Model Exchange
    (``plant.fmi_version = 3``, ``plant.fmu_kind = "me"``): the ME FMU of this tree against
    ``baseline_fmu`` (e.g. the one of another commit, built there with ``build_fmu(3, "me",
    out=...)``), which the master gets in place of its own build; alternating, in this process.
    Prints the best wall time of each, the ratio, and how far the encoder counts differ.

    Run: .venv/bin/python bench/bench_me.py fig7 BASELINE.fmu [repeats]
    """
    import tempfile

    import fmu.build
    from cosim.runner import run_to_dir
    from cosim.scenario import load_scenario

    base = load_scenario("paper-fig7")
    doc = base.model_dump()
    doc["plant"] = {**doc["plant"], "fmi_version": 3, "fmu_kind": "me"}
    doc["outputs"] = {**doc["outputs"], "plots": False}
    sc = type(base).model_validate(doc)
    own = build_fmu(3, "me")
    paths = {"this tree": own, "baseline": Path(baseline_fmu)}
    best = {k: float("inf") for k in paths}
    beta = {}
    real_build = fmu.build.build_fmu
    try:
        for _ in range(repeats):
            for name, path in paths.items():
                fmu.build.build_fmu = lambda *a, _p=path, **k: _p
                with tempfile.TemporaryDirectory() as out:
                    t0 = time.perf_counter()
                    s = run_to_dir(sc, Path(out))
                    best[name] = min(best[name], time.perf_counter() - t0)
                    assert s["status"] == "ok", s["message"]
                    beta[name] = np.genfromtxt(Path(out) / "results.csv", delimiter=",", names=True)["beta_counts"]
    finally:
        fmu.build.build_fmu = real_build
    for name in paths:
        print(f"paper-fig7, ME FMU of {name:10s}: {best[name]:7.2f} s (best of {repeats})")
    print(f"ratio this tree / baseline: {best['this tree'] / best['baseline']:.3f}")
    d = np.abs(beta["this tree"] - beta["baseline"])
    print(f"encoder counts: max |difference| {d.max():.0f}, rows differing {int((d > 0).sum())} of {len(d)}")

if __name__ == "__main__":
    if len(sys.argv) > 2 and sys.argv[1] == "fig7":
        bench_fig7(sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 2)
    else:
        main(float(sys.argv[1]) if len(sys.argv) > 1 else 2.0)
