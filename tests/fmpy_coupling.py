"""The coupling of the README's "Use the controller in another tool", written with FMPy only.

At each communication point t (step h = 1 / (control rate x fine ratio)): read the plant's beta and
dp, set them on the controller, read the controller's u_valve, set it on the plant, then doStep
both over [t, t + h]. Nothing of the project is imported: this is what another tool does with the
two FMUs.
"""
from __future__ import annotations

import shutil

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave


class Slave:
    """An FMI 2 or 3 Co-Simulation FMU opened with FMPy: ``get``/``set`` by name, ``step``."""

    def __init__(self, path, name: str, start: dict | None = None):
        md = read_model_description(str(path))
        self.md = md
        self.v3 = md.fmiVersion.startswith("3")
        self.dir = extract(str(path))
        cls = FMU3Slave if self.v3 else FMU2Slave
        token = md.instantiationToken if self.v3 else md.guid
        self.fmu = cls(guid=token, unzipDirectory=self.dir, modelIdentifier=md.coSimulation.modelIdentifier,
                       instanceName=name)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu.instantiate()
        if self.v3:
            self.set(start or {})
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.set(start or {})
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    @property
    def default_step(self) -> float:
        return float(self.md.defaultExperiment.stepSize)

    def get(self, *names):
        vrs = [self.vr[n] for n in names]
        return self.fmu.getFloat64(vrs) if self.v3 else self.fmu.getReal(vrs)

    def set(self, values: dict) -> None:
        if not values:
            return
        vrs, vals = [self.vr[n] for n in values], [float(x) for x in values.values()]
        if self.v3:
            self.fmu.setFloat64(vrs, vals)
        else:
            self.fmu.setReal(vrs, vals)

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(t, h)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def couple(plant_fmu, ctrl_fmu, duration: float, control_rate: float, fine_ratio: int, plant_start=None,
           plant_events=()):
    """Run the closed loop; returns the controller's ``counts``, ``reference_counts`` and ``u_dac``
    at every controller instant ``t_j = j / control_rate``, ``j = 0..round(duration * control_rate)``.

    ``plant_events``: ``(j, {name: value})`` set on the plant at instant ``j``, before its step.
    """
    plant = Slave(plant_fmu, "plant", plant_start)
    ctrl = Slave(ctrl_fmu, "ctrl")
    Ts = 1.0 / control_rate
    h = Ts / fine_ratio
    n_ctrl = int(round(duration / Ts))
    events = dict(plant_events)
    out = {"counts": [], "reference_counts": [], "u_dac": []}
    t = 0.0
    try:
        for j in range(n_ctrl + 1):
            for k in range(fine_ratio):
                beta, dp = plant.get("beta", "dp")
                ctrl.set({"beta": beta, "dp": dp})
                if k == 0:
                    for name, val in zip(out, ctrl.get(*out)):
                        out[name].append(val)
                    if j == n_ctrl:
                        break
                    if j in events:
                        plant.set(events[j])
                (u,) = ctrl.get("u_valve")
                plant.set({"u_valve": u})
                plant.step(t, h)
                ctrl.step(t, h)
                t += h
    finally:
        plant.close()
        ctrl.close()
    return out
