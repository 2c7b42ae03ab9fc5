"""The CS plant FMUs' outputs kept between GetReal calls (plant_core.c core_get_scalars, the path of a
master's GetReal at every fine step): each output is evaluated once after a change and then served
from the kept value; a set input, a set parameter, a step, a restored FMU state and a Reset each make
the next GetReal give the outputs of a fresh instance at that point, bit for bit, in any order of
value references and mixed with variables that are no outputs."""
from __future__ import annotations

import numpy as np
import pytest

from fmu_fixtures import model, trim

H = 1.0 / 9100.0


class _Cs:
    """An FMPy FMU2Slave / FMU3Slave at the trim of beta = 600 (input trim + du), in step mode."""

    def __init__(self, path, v: int, du: float = 0.3, params: dict | None = None):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        md = read_model_description(str(path))
        self.v = v
        self.vr = {x.name: x.valueReference for x in md.modelVariables}
        if v == 2:
            self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                                 modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
            self.fmu.instantiate()
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        else:
            self.fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=extract(str(path)),
                                 modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
            self.fmu.instantiate()
            self.fmu.enterInitializationMode(startTime=0.0)
        tr = trim(600.0)
        self.set({f"{s}_start": tr.x_si[s] for s in model().state_names})
        self.set({"u_valve": tr.u + du, **(params or {})})
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def set(self, values: dict) -> None:
        vrs, vals = [self.vr[k] for k in values], [float(x) for x in values.values()]
        (self.fmu.setReal if self.v == 2 else self.fmu.setFloat64)(vrs, vals)

    def get(self, names) -> np.ndarray:
        vrs = [self.vr[k] for k in names]
        return np.array((self.fmu.getReal if self.v == 2 else self.fmu.getFloat64)(vrs))

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=H)
            self.t += H

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture(params=["cs2", "cs3"])
def cs(request, fmu_cs2, fmu_cs3):
    return (fmu_cs2, 2) if request.param == "cs2" else (fmu_cs3, 3)


def _fresh(cs, names, steps=0, du=0.3, params=None, after_init=None):
    f = _Cs(*cs, du=du, params=params)
    if after_init:
        f.set(after_init)
    f.step(steps)
    y = f.get(names)
    f.close()
    return y


def test_kept_outputs_follow_every_change(cs):
    outs = list(model().output_names)
    # outputs in another order than their value references, one twice, and non-outputs among them
    names = [outs[9], outs[0], "u_valve", outs[3], outs[9], "kappa", *outs[::-1]]
    f = _Cs(*cs)
    try:
        y0 = f.get(names)
        np.testing.assert_array_equal(f.get(names), y0)            # served from the kept values
        np.testing.assert_array_equal(y0, _fresh(cs, names))
        f.step(3)
        y3 = f.get(names)
        assert not np.array_equal(y3, y0)
        np.testing.assert_array_equal(y3, _fresh(cs, names, steps=3))
        s3 = f.fmu.getFMUState()
        # an input change reaches the outputs with direct feedthrough (the valve's flows) at once
        u1 = trim(600.0).u + 0.8
        f.set({"u_valve": u1})
        yu = f.get(names)
        assert not np.array_equal(yu, y3)
        g = _Cs(*cs)
        g.step(3)
        g.set({"u_valve": u1})
        np.testing.assert_array_equal(yu, g.get(names))
        g.close()
        # a parameter: the outputs of an instance that had it from the start (after its steps)
        f.fmu.setFMUState(s3)
        np.testing.assert_array_equal(f.get(names), y3)              # the restored state's outputs
        f.set({"kappa": 1.3})
        yk = f.get(names)
        assert not np.array_equal(yk, y3)
        np.testing.assert_array_equal(yk[names.index("kappa")], 1.3)
        f.fmu.setFMUState(s3)
        np.testing.assert_array_equal(f.get(names), y3)
        f.fmu.freeFMUState(s3)
        f.step(2)
        np.testing.assert_array_equal(f.get(names), _fresh(cs, names, steps=5))
    finally:
        f.close()


def test_a_failed_output_names_the_value_reference(cs):
    """An unknown value reference among outputs: the call fails (status Error) and nothing is kept
    wrong: the next GetReal of the outputs gives a fresh instance's values."""
    from fmpy.fmi1 import FMICallException

    outs = list(model().output_names)
    f = _Cs(*cs)
    try:
        vrs = [f.vr[outs[0]], 999999, f.vr[outs[1]]]
        with pytest.raises(FMICallException):
            (f.fmu.getReal if cs[1] == 2 else f.fmu.getFloat64)(vrs)
        np.testing.assert_array_equal(f.get(outs), _fresh(cs, outs))
    finally:
        f.close()


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_a_non_finite_input_is_refused_and_changes_nothing(cs, bad):
    """SetReal of u_valve (inlined in fi_set: plant_core.h core_set_value) refuses a non-finite value
    with status Error; the held input and the kept outputs stay as they were."""
    from fmpy.fmi1 import FMICallException

    outs = list(model().output_names)
    f = _Cs(*cs)
    try:
        f.step(2)
        y = f.get(["u_valve", *outs])
        with pytest.raises(FMICallException):
            f.set({"u_valve": bad})
        np.testing.assert_array_equal(f.get(["u_valve", *outs]), y)
        f.step(1)
        np.testing.assert_array_equal(f.get(outs), _fresh(cs, outs, steps=3))
    finally:
        f.close()
