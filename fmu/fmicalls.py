"""What the FMI 2 and FMI 3 call layers (:mod:`fmu.fmi2`, :mod:`fmu.fmi3`) have in common.

A subclass sets ``major`` and the FMPy method names that differ between the versions; the life
cycle (reset, terminate, free without a second unload, unload once), the event iteration after
initialisation and the FMU-state calls are written once here.
"""
from __future__ import annotations

from typing import Any


class FmiCalls:
    #: set by the subclass: FMPy's FMU object, the instance, whether the binary is loaded
    fmu: Any
    inst: Any
    _loaded: bool
    major = 0
    #: FMPy's names of the version's discrete-state update and FMU-state calls
    _update_discrete = ""
    _state_calls = ("", "", "")

    def name(self, what: str) -> str:
        return f"fmi{self.major}{what}"

    # -- life cycle ------------------------------------------------------------------------------
    def reset(self):
        self.fmu.reset()

    def terminate(self):
        self.fmu.terminate()

    def free(self):
        # fmiFreeInstance only: FMPy's freeInstance() also unloads the library, and unload() would
        # then dlclose it a second time (undefined behaviour: it can close another library)
        try:
            getattr(self.fmu, self.name("FreeInstance"))(self.fmu.component)
        finally:
            self.inst = None
            self.fmu.component = None
            self._released()

    def unload(self):
        """Unload the binary, once (after :meth:`free`)."""
        if self._loaded:
            self._loaded = False
            self._released()
            self.fmu.freeLibrary()

    def _released(self):
        """Hook: the instance or the library is gone (FMI 2 drops its logger callbacks)."""

    def event_iteration(self):
        """Event mode after initialisation of an ME FMU -> continuous-time mode (no integrator)."""
        update = getattr(self.fmu, self._update_discrete)
        while True:
            res = update()
            needed, terminate = res[0], res[1]
            if terminate or not needed:
                break
        self.fmu.enterContinuousTimeMode()

    # -- FMU state -------------------------------------------------------------------------------
    def get_state(self):
        return getattr(self.fmu, self._state_calls[0])()

    def set_state(self, s):
        getattr(self.fmu, self._state_calls[1])(s)

    def free_state(self, s):
        getattr(self.fmu, self._state_calls[2])(s)
