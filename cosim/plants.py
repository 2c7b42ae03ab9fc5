"""Plants the master can drive, all behind the uniform interface of :class:`fmu.loader.FmuPlant`.

* ``builtin``: our FMI 2.0/3.0 CS (or ME) FMU of the CasADi model, built and cached on first use;
* ``fmu``: any FMI 2.0/3.0 FMU, its variables named by the scenario's ``plant.mapping``;
* ``casadi``: the CasADi reference model stepped in-process by CVODES (slow; the yardstick).

The interface used by the master (:class:`cosim.protocols.Plant`): ``setup(start_time,
start_values)``, ``bind(inputs, outputs)`` returning an object with ``step(h, u_values) -> outputs``
and ``read() -> outputs``, ``close()``.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from models.parameters import ParameterSet
from models.plant import build_plant
from models.simulate import make_stepper


class CasadiPlant:
    """The CasADi plant stepped by CVODES in-process (no FMU)."""

    def __init__(self, params: ParameterSet):
        self.params = params
        self.model = build_plant(params.options)
        self._pv = np.asarray(params.vector())
        self._steppers: dict[float, Any] = {}   # h [s] -> CVODES stepper (casadi.Function)
        self.z = np.zeros(len(self.model.state_names))  # scaled state; setup() sets the start
        self.time = 0.0

    @property
    def output_names(self):
        return self.model.output_names

    def setup(self, start_time: float = 0.0, start_values: dict | None = None) -> "CasadiPlant":
        x = {}
        for name, val in (start_values or {}).items():
            base = name[:-6] if name.endswith("_start") else name
            if base not in self.model.state_names:
                raise ValueError(f"unknown start value '{name}'; states: {', '.join(self.model.state_names)}")
            x[base] = val
        missing = set(self.model.state_names) - set(x)
        if missing:
            raise ValueError(f"start values missing for states {sorted(missing)}")
        self.z = self.model.to_scaled([x[n] for n in self.model.state_names])
        self.time = start_time
        return self

    def bind(self, inputs, outputs) -> "_CasadiBinding":
        if list(inputs) != [self.model.input_name]:
            raise ValueError(f"the CasADi plant has one input '{self.model.input_name}', got {inputs}")
        idx = []
        for name in outputs:
            if name not in self.model.output_names:
                raise ValueError(f"unknown output '{name}'; available: {', '.join(self.model.output_names)}")
            idx.append(self.model.output_index(name))
        return _CasadiBinding(self, idx)

    def stepper(self, h: float):
        key = round(h, 15)
        if key not in self._steppers:
            self._steppers[key] = make_stepper(self.model, h, rtol=1e-9, atol=1e-11)
        return self._steppers[key]

    def close(self) -> None:
        pass


class _CasadiBinding:
    def __init__(self, plant: CasadiPlant, idx):
        self.plant = plant
        self.idx = idx
        self.u = 0.0

    def step(self, h, u_values):
        pl = self.plant
        self.u = float(u_values[0])
        pl.z = np.asarray(pl.stepper(h)(pl.z, self.u, pl._pv)).ravel()
        pl.time += h
        return self.read()

    def read(self):
        pl = self.plant
        y = np.asarray(pl.model.h(pl.z, self.u, pl._pv)).ravel()
        return y[self.idx]
