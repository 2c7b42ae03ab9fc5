"""Timed events of a scenario (``[[events]]``): changes of the plant, the controller or the
reference at a controller instant, checked before the run starts and recorded.

An event at ``time`` takes effect at the first controller instant ``t_j >= time``: plant
parameters before the plant is advanced from ``t_j``, controller settings before ``u_j`` is
computed, the reference from ``y_d(t_j)`` on.
"""
from __future__ import annotations

import math

from .result import AppliedEvent
from .scenario import Event, Scenario

#: built-in plant parameters that are controller settings: changed in the master, not the FMU
MASTER_PARAMETERS = ("kp", "dp_command_gain")


class EventSchedule:
    """The scenario's events in time order, with the controller instant each applies at."""

    def __init__(self, sc: Scenario):
        self.sc = sc
        Ts = sc.Ts
        self.events = sorted(sc.events, key=lambda e: e.time)
        self.index = [int(math.ceil(e.time / Ts - 1e-9)) for e in self.events]
        self._next = 0
        self.applied: list[AppliedEvent] = []

    def __len__(self) -> int:
        return len(self.events)

    def check(self, plant, controller, params) -> None:
        """Refuse, before the run, keys the plant or the controller cannot change."""
        spec = self.sc.plant
        for i, ev in enumerate(self.events):
            for key in ev.set:
                where = f"events.{i}.set.{key}"
                if key.startswith("plant.parameters."):
                    self._check_parameter(key[len("plant.parameters."):], where, spec, plant, params)
                elif key.startswith("controller."):
                    if not hasattr(controller, "set_design"):
                        raise ValueError(f"{where}: only the adaptive pole-placement controller "
                                         "(controller.kind = 'adaptive') takes controller changes")

    @staticmethod
    def _check_parameter(name, where, spec, plant, params) -> None:
        if spec.kind == "casadi":
            raise ValueError(f"{where}: the CasADi reference plant takes no events; use plant.kind = 'builtin'")
        if spec.kind == "builtin":
            from models.parameters import PAPER_PARAMETERS

            known = {p.name: p for p in PAPER_PARAMETERS}
            p = known.get(name)
            if p is None:
                raise ValueError(f"{where}: the built-in plant has no parameter '{name}' ('pneumo params' lists them)")
            if name in MASTER_PARAMETERS:
                return
            if p.role != "plant" or p.fixed:
                raise ValueError(f"{where}: '{name}' cannot change during a run "
                                 f"({'a controller setting' if p.role != 'plant' else 'fixed at initialisation'})")
            return
        info = plant.info["parameters"]
        if name not in info:
            raise ValueError(f"{where}: the FMU has no parameter '{name}' (its parameters: "
                             f"{', '.join(sorted(info)) or 'none'})")
        if info[name].get("variability") != "tunable":
            raise ValueError(f"{where}: the FMU's parameter '{name}' is {info[name].get('variability')}, "
                             "not tunable: it cannot change during a run")

    def due(self, j: int) -> list[Event]:
        """The events that apply at controller instant ``j`` (each returned once)."""
        out = []
        while self._next < len(self.events) and self.index[self._next] <= j:
            out.append(self.events[self._next])
            self._next += 1
        return out

    def apply(self, ev: Event, t: float, plant, controller, master_values: dict, yref, j: int) -> None:
        """Carry out ``ev`` at ``t = t_j``; ``master_values`` holds the master's ``kp`` and ``G``."""
        fmu_values = {}
        for key, val in ev.set.items():
            if key.startswith("plant.parameters."):
                name = key[len("plant.parameters."):]
                if self.sc.plant.kind == "builtin" and name in MASTER_PARAMETERS:
                    master_values["kp" if name == "kp" else "G"] = float(val)
                else:
                    fmu_values[name] = float(val)
            elif key == "controller.forgetting":
                controller.rls.forgetting = float(val)
            elif key == "controller.poles.wn":
                controller.set_design(wn=float(val))
            elif key == "controller.poles.zeta":
                controller.set_design(zeta=float(val))
            elif key == "controller.estimation":
                controller.estimating = bool(val)
            elif key == "reference.nominal":
                nominal = master_values.setdefault("nominal", self.sc.reference.nominal)
                yref[j:] += float(val) - nominal
                master_values["nominal"] = float(val)
        if fmu_values:
            plant.set_parameters(fmu_values)
        self.applied.append(AppliedEvent(time=float(ev.time), applied_at_s=float(t), set=dict(ev.set)))
