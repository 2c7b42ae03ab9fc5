"""FMI 3.0 calls of an FMU for :class:`fmu.loader.FmuPlant` (over FMPy's ``fmpy.fmi3``).

Arrays are passed row-major with ``nValues`` = the total element count; structural parameters are
set in configuration mode between instantiation and initialisation.
"""
from __future__ import annotations

from ctypes import POINTER, c_bool, c_double, c_float, c_int, c_size_t, c_uint, c_void_p, byref

from .fmicalls import FmiCalls
from .fmulog import fmi3_logger

MAJOR = 3
_INT_SETTERS = {"Int8": "setInt8", "UInt8": "setUInt8", "Int16": "setInt16", "UInt16": "setUInt16",
                "Int32": "setInt32", "UInt32": "setUInt32", "Int64": "setInt64", "UInt64": "setUInt64"}


class Fmi3(FmiCalls):
    major = 3
    _update_discrete = "updateDiscreteStates"
    _state_calls = ("getFMUState", "setFMUState", "freeFMUState")

    def __init__(self, md, unzip_dir: str, ident: str, kind: str, instance_name: str, log):
        from fmpy.fmi3 import FMU3Model, FMU3Slave

        cls = FMU3Slave if kind == "cs" else FMU3Model
        self.kind = kind
        self.log = log
        self.instance_name = instance_name
        self.fmu = cls(guid=md.instantiationToken, unzipDirectory=unzip_dir, modelIdentifier=ident,
                       instanceName=instance_name)
        self.dll = self.fmu.dll
        self.inst = None
        self._loaded = True

    # -- life cycle ----------------------------------------------------------------------------
    def instantiate(self, logging_on: bool = False) -> None:
        # FMPy keeps the ctypes callback on the FMU object (self.fmu.logMessage), which this object
        # keeps until after unload(); the Python function is kept here as well
        self._logger = fmi3_logger(self.log, self.instance_name)
        self.fmu.instantiate(loggingOn=logging_on, logMessage=self._logger)
        self.inst = c_void_p(self.fmu.component)

    def configure(self, structural) -> None:
        """Set structural parameters: ``structural`` is a list of (variable, int value)."""
        if not structural:
            return
        f = self.fmu
        f.enterConfigurationMode()
        self.set_structural(structural)
        f.exitConfigurationMode()

    def initialise(self, start_time, stop_time, tolerance, push) -> None:
        f = self.fmu
        push()
        f.enterInitializationMode(tolerance=tolerance, startTime=start_time, stopTime=stop_time)
        push()
        f.exitInitializationMode()

    # -- values (slow path) -------------------------------------------------------------------
    def set_values(self, items) -> None:
        for typ in ("Float64", "Float32"):
            group = [(r, vs) for r, vs in items if r.type == typ]
            if not group:
                continue
            vrs = [r.vr for r, _ in group]
            flat = [x for _, vs in group for x in vs]
            (self.fmu.setFloat64 if typ == "Float64" else self.fmu.setFloat32)(vrs, flat)

    def set_structural(self, items) -> None:
        for v, x in items:
            getattr(self.fmu, _INT_SETTERS[v.type])([v.valueReference], [int(x)])

    def get_values(self, refs) -> list[list[float]]:
        out = []
        for r in refs:
            fn = self.fmu.getFloat64 if r.type == "Float64" else self.fmu.getFloat32
            out.append([float(x) for x in fn([r.vr], nValues=r.size)])
        return out

    # -- hot path -----------------------------------------------------------------------------
    def raw_real(self, type_: str):
        dll, inst = self.dll, self.inst
        ct = c_double if type_ == "Float64" else c_float
        setr, getr = dll[f"fmi3Set{type_}"], dll[f"fmi3Get{type_}"]
        for f in (setr, getr):
            f.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(ct), c_size_t]
            f.restype = c_int
        return ((lambda vr, n, buf, nv: setr(inst, vr, n, buf, nv)), (lambda vr, n, buf, nv: getr(inst, vr, n, buf, nv)),
                f"fmi3Set{type_}", f"fmi3Get{type_}", setr, getr)

    def raw_dostep(self):
        ds = self.dll["fmi3DoStep"]
        ds.argtypes = [c_void_p, c_double, c_double, c_bool, POINTER(c_bool), POINTER(c_bool),
                       POINTER(c_bool), POINTER(c_double)]
        ds.restype = c_int
        ev, term, early, last = c_bool(), c_bool(), c_bool(), c_double()
        rev, rterm, rearly, rlast = byref(ev), byref(term), byref(early), byref(last)
        inst = self.inst
        self.terminate_flag = term
        return (lambda t, h: ds(inst, t, h, True, rev, rterm, rearly, rlast)), ds
