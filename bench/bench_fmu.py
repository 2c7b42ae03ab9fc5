"""Cost of one communication step of the plant FMUs at the master's fine step h = 1/9100 s.

Prints microseconds per step (no timed asserts) for
* the FMI 2.0 / 3.0 CS FMU through FMPy (FMU2Slave.doStep / FMU3Slave.doStep, and the usual
  setReal + doStep + getReal triple), through FmuPlant.bind().step, and the bare C doStep through ctypes;
* the FMI 3.0 ME FMU through FmuPlant.bind().step (CVODE between communication points);
* the CasADi reference (models.simulate.simulate, CVODES, default and test tolerances) per interval;
and the ratios to the reference, plus the real-time factor (simulated s per wall s; the master
needs 20x including everything else).

Run: .venv/bin/python bench/bench_fmu.py
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402

from fmu.build import build_fmu  # noqa: E402
from fmu.loader import FmuPlant  # noqa: E402
from models.parameters import ParameterSet  # noqa: E402
from models.plant import build_plant  # noqa: E402
from models.simulate import simulate  # noqa: E402
from models.trim import find_trim  # noqa: E402

H = 1.0 / 9100.0


def inputs(u0, n):
    t = np.arange(n) * H
    return u0 + 0.5 * np.sin(2 * np.pi * 2.0 * t) + np.where(t > 0.01, 0.2, 0.0)


def bench_fmpy(path, v, u, n):
    md = read_model_description(str(path))
    d = extract(str(path))
    cls = FMU2Slave if v == 2 else FMU3Slave
    tok = md.guid if v == 2 else md.instantiationToken
    fmu = cls(guid=tok, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="b")
    fmu.instantiate()
    if v == 2:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    else:
        fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    vr = {x.name: x.valueReference for x in md.modelVariables}
    uvr, yvr = [vr["u_valve"]], [vr["dp"], vr["beta"]]
    setr = fmu.setReal if v == 2 else fmu.setFloat64
    getr = fmu.getReal if v == 2 else fmu.getFloat64
    t = 0.0
    t0 = time.perf_counter()
    for k in range(n):
        setr(uvr, [u[k]])
        fmu.doStep(t, H)
        t += H
        getr(yvr)
    triple = (time.perf_counter() - t0) / n
    setr(uvr, [u[0]])
    t0 = time.perf_counter()
    for k in range(n):
        fmu.doStep(t, H)
        t += H
    dostep = (time.perf_counter() - t0) / n
    fmu.terminate()
    fmu.freeInstance()
    return dostep, triple


def bench_bind(path, u, n):
    with FmuPlant.open(path) as plant:
        plant.setup()
        io = plant.bind(inputs=["u_valve"], outputs=["dp", "beta"])
        t0 = time.perf_counter()
        for k in range(n):
            io.step(H, u[k])
        per = (time.perf_counter() - t0) / n
        # bare C doStep through ctypes (no input/output transfer)
        raw = plant._raw_dostep
        tt = plant.time
        t0 = time.perf_counter()
        for k in range(n):
            raw(tt, H)
            tt += H
        bare = (time.perf_counter() - t0) / n
    return per, bare


def bench_reference(z0, u, n, **tol):
    P = ParameterSet.paper()
    m = build_plant(P.options)
    t = np.arange(n + 1) * H
    t0 = time.perf_counter()
    simulate(t, u[:n], z0, P, m, **tol)
    return (time.perf_counter() - t0) / n


def main():
    P = ParameterSet.paper()
    tr = find_trim(P["beta_mid_counts"], P)
    n = 9100  # one simulated second
    u = inputs(tr.u, n)
    print(f"plant FMU benchmark: h = 1/9100 s, {n} steps (1 s simulated), sine + step input at the trim")
    ref = bench_reference(tr.z, u, 2000)
    ref_tight = bench_reference(tr.z, u, 2000, rtol=1e-12, atol=1e-14)
    print(f"  CasADi reference simulate() (CVODES rtol 1e-10):     {ref * 1e6:8.1f} us/step")
    print(f"  CasADi reference simulate() (CVODES rtol 1e-12):     {ref_tight * 1e6:8.1f} us/step")
    rows = []
    for v in (2, 3):
        path = build_fmu(v, "cs")
        dostep, triple = bench_fmpy(path, v, u, n)
        per, bare = bench_bind(path, u, n)
        name = f"FMI{v} CS"
        rows += [(f"{name} FMPy doStep only", dostep), (f"{name} FMPy set+doStep+get", triple),
                 (f"{name} FmuPlant bind().step", per), (f"{name} bare C doStep (ctypes)", bare)]
    me = build_fmu(3, "me")
    n_me = 910
    per_me, _ = bench_bind(me, u, n_me)
    rows.append(("FMI3 ME FmuPlant bind().step (CVODE)", per_me))
    for label, s in rows:
        print(f"  {label:44s} {s * 1e6:8.1f} us/step  = {s / ref:6.3f} x reference  "
              f"real-time factor {H / s:7.1f}")


if __name__ == "__main__":
    main()
