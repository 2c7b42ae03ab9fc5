"""FMI 2.0 calls of an FMU for :class:`fmu.loader.FmuPlant` (over FMPy's ``fmpy.fmi2``).

The slow calls go through FMPy (which raises on an error status); the hot-path calls are the
FMU's own C functions through ctypes with the instance bound, returning the FMI status.
"""
from __future__ import annotations

from ctypes import POINTER, c_double, c_int, c_size_t, c_uint, c_void_p

from .fmicalls import FmiCalls
from .fmulog import fmi2_callbacks, release_fmi2_callbacks

MAJOR = 2


class Fmi2(FmiCalls):
    major = 2
    _update_discrete = "newDiscreteStates"
    _state_calls = ("getFMUstate", "setFMUstate", "freeFMUstate")

    def __init__(self, md, unzip_dir: str, ident: str, kind: str, instance_name: str, log):
        from fmpy.fmi2 import FMU2Model, FMU2Slave

        cls = FMU2Slave if kind == "cs" else FMU2Model
        self.kind = kind
        self.log = log
        self.fmu = cls(guid=md.guid, unzipDirectory=unzip_dir, modelIdentifier=ident, instanceName=instance_name)
        self.dll = self.fmu.dll
        self._callbacks, self._log_key = fmi2_callbacks(log)
        self.inst = None
        self._loaded = True

    # -- life cycle ----------------------------------------------------------------------------
    def instantiate(self, logging_on: bool = False) -> None:
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        self.inst = c_void_p(self.fmu.component)

    def configure(self, structural) -> None:
        if structural:
            names = ", ".join(v.name for v, _ in structural)
            raise ValueError(f"structural parameters ({names}) exist only in FMI 3 FMUs")

    def initialise(self, start_time, stop_time, tolerance, push) -> None:
        f = self.fmu
        f.setupExperiment(tolerance=tolerance, startTime=start_time, stopTime=stop_time)
        push()
        f.enterInitializationMode()
        push()
        f.exitInitializationMode()

    def _released(self):
        release_fmi2_callbacks(self._log_key)

    # -- values (slow path) -------------------------------------------------------------------
    def set_values(self, items) -> None:
        """``items``: list of (Ref-like with .vr, .type, values list)."""
        vrs = [r.vr for r, _ in items]
        vals = [vs[0] for _, vs in items]
        self.fmu.setReal(vrs, vals)

    def set_structural(self, items) -> None:  # pragma: no cover - FMI 2 has none
        raise ValueError("FMI 2 has no structural parameters")

    def get_values(self, refs) -> list[list[float]]:
        vals = self.fmu.getReal([r.vr for r in refs])
        return [[float(x)] for x in vals]

    # -- hot path -----------------------------------------------------------------------------
    def raw_real(self, type_: str):
        """(set, get, set_name, get_name) taking ``(vr_array, n_vr, buffer, n_values)``."""
        dll, inst = self.dll, self.inst
        setr, getr = dll["fmi2SetReal"], dll["fmi2GetReal"]
        for f in (setr, getr):
            f.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]
            f.restype = c_int
        return ((lambda vr, n, buf, nv: setr(inst, vr, n, buf)), (lambda vr, n, buf, nv: getr(inst, vr, n, buf)),
                "fmi2SetReal", "fmi2GetReal", setr, getr)

    def raw_dostep(self):
        ds = self.dll["fmi2DoStep"]
        ds.argtypes = [c_void_p, c_double, c_double, c_int]
        ds.restype = c_int
        inst = self.inst
        return (lambda t, h: ds(inst, t, h, 1)), ds
