"""Uniform plant interface over FMPy for the co-simulation master.

Any FMI 2.0 or 3.0 FMU, Co-Simulation or Model Exchange, is driven the same way::

    plant = FmuPlant.open("plant.fmu", instance_name="plant")   # validates the archive
    plant.info                                   # fmi_version, kind, model_name, inputs, outputs, parameters
    plant.set_parameters({"p_supply": 7e5})      # unknown names -> UnknownVariableError (a ValueError)
    plant.setup(start_time=0.0, start_values={"p_a_start": 5e5})
    io = plant.bind(inputs=["u_valve"], outputs=["dp", "beta"])
    y = io.step(1 / 9100, [0.1])                 # set inputs, advance, return outputs (preallocated)
    s = plant.get_state(); plant.set_state(s); plant.reset(); plant.close()

``io.step`` is the hot path: it calls the FMU's C functions directly through ctypes with value
references resolved once and preallocated buffers, so one call costs a few microseconds on top of
the FMU's own work. The array it returns is reused by the next call; copy it to keep it.

Model Exchange FMUs are integrated between communication points with SUNDIALS CVODE (BDF, from
``fmpy.sundials``), restarted at every communication point because the input is held constant
over each step (zero-order hold), exactly like the reference :func:`models.simulate.simulate`.
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
import tempfile
import zipfile
from ctypes import POINTER, byref, c_bool, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path, PurePosixPath

import numpy as np

from .errors import (CorruptFmuError, FmuCallError, FmuUsageError, MissingModelDescriptionError,
                     NoBinaryError, NotAnFmuError, UnknownVariableError, UnsafeArchiveError)

__all__ = ["FmuPlant", "BoundIO", "FmuState", "check_archive"]

_PLATFORM2 = "linux64"
_PLATFORM3 = "x86_64-linux"
_SO = ".so"
_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]


def _status_text(st: int) -> str:
    return _STATUS[st] if 0 <= st < len(_STATUS) else f"illegal status {st}"


# ---------------------------------------------------------------------------------------------
# archive checks


def check_archive(path: str | os.PathLike) -> list[str]:
    """Check that ``path`` is a readable, safe FMU archive; return its member names.

    Raises NotAnFmuError, CorruptFmuError, UnsafeArchiveError or MissingModelDescriptionError.
    """
    p = Path(path)
    if not p.exists():
        raise NotAnFmuError(f"FMU file '{p}' does not exist; check the path or build one with 'pneumo build-fmu'")
    if not p.is_file():
        raise NotAnFmuError(f"'{p}' is not a file; pass the path of a .fmu archive")
    if not zipfile.is_zipfile(p):
        raise NotAnFmuError(f"'{p}' is not an FMU: it is not a ZIP archive; pass a .fmu file "
                            "(e.g. one built with 'pneumo build-fmu')")
    try:
        with zipfile.ZipFile(p) as zf:
            infos = zf.infolist()
            bad = zf.testzip()
    except Exception as exc:  # BadZipFile, zlib.error, EOFError, OSError, ...
        raise CorruptFmuError(f"FMU '{p}' is a corrupt ZIP archive ({exc}); rebuild or re-download it") from None
    if bad is not None:
        raise CorruptFmuError(f"FMU '{p}' is corrupt: member '{bad}' fails its CRC check; rebuild or re-download it")
    names = []
    for info in infos:
        n = info.filename
        pp = PurePosixPath(n.replace("\\", "/"))
        if n.startswith(("/", "\\")) or (len(n) > 1 and n[1] == ":") or ".." in pp.parts:
            raise UnsafeArchiveError(
                f"FMU '{p}' contains the unsafe entry '{n}' (absolute path or '..'), which would be "
                "written outside the extraction directory; refusing to extract it. Rebuild the FMU "
                "with a tool that stores relative paths")
        names.append(n)
    if "modelDescription.xml" not in names:
        raise MissingModelDescriptionError(
            f"FMU '{p}' has no modelDescription.xml at the archive root; it is not a valid FMU "
            "(rebuild it, and zip the contents of the FMU directory, not the directory itself)")
    return names


def _read_description(path: Path, validate: bool):
    from fmpy import read_model_description

    try:
        return read_model_description(str(path), validate=validate)
    except Exception as exc:  # fmpy raises plain Exceptions for schema and parse errors
        lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()]
        detail = "; ".join(lines[:4]) or type(exc).__name__
        if len(lines) > 4:
            detail += f" (and {len(lines) - 4} more)"
        raise CorruptFmuError(
            f"FMU '{path}' has an invalid modelDescription.xml: {detail}"
            + "; fix the FMU or open it with validate=False") from None


# ---------------------------------------------------------------------------------------------
# the plant


class FmuState:
    """Opaque saved FMU state (from :meth:`FmuPlant.get_state`)."""

    __slots__ = ("_ptr", "time", "_owner", "__weakref__")

    def __init__(self, ptr, time, owner):
        self._ptr = ptr
        self.time = time
        self._owner = owner

    def __repr__(self):
        return f"<FmuState t={self.time:.6g}>"


class FmuPlant:
    """A plant simulated by an FMU; create with :meth:`open`."""

    def __init__(self):  # use FmuPlant.open
        self._fmu = None
        self._dir = None
        self._closed = True

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | os.PathLike, instance_name: str = "plant", kind: str | None = None,
             validate: bool = True, tolerance: float | None = None) -> "FmuPlant":
        """Check and extract the FMU at ``path`` and load its binary.

        Parameters
        ----------
        kind : "cs", "me" or None
            Which interface to use when the FMU offers both (default: Co-Simulation).
        validate : bool
            Validate modelDescription.xml against the FMI schema.
        tolerance : float, optional
            Relative tolerance of the CVODE integration of Model Exchange FMUs (default 1e-12);
            for Co-Simulation FMUs it is passed to the FMU at initialisation when given.
        """
        self = cls()
        path = Path(path)
        names = check_archive(path)
        md = _read_description(path, validate)
        version = md.fmiVersion
        if version not in ("2.0",) and not version.startswith("3."):
            raise CorruptFmuError(f"FMU '{path}' uses FMI {version}; only FMI 2.0 and 3.0 are supported")
        major = 2 if version == "2.0" else 3
        available = {"cs": md.coSimulation, "me": md.modelExchange}
        if kind is None:
            kind = "cs" if md.coSimulation is not None else "me"
        if kind not in ("cs", "me"):
            raise FmuUsageError(f"kind = {kind!r}: use 'cs', 'me' or None")
        if available[kind] is None:
            offered = [k for k, v in available.items() if v is not None]
            raise FmuUsageError(f"FMU '{path}' has no {'Co-Simulation' if kind == 'cs' else 'Model Exchange'} "
                                f"interface (it offers: {', '.join(offered) or 'none'}); pass kind={offered[0]!r}"
                                if offered else f"FMU '{path}' declares no interface")
        ident = available[kind].modelIdentifier
        plat = _PLATFORM2 if major == 2 else _PLATFORM3
        lib = f"binaries/{plat}/{ident}{_SO}"
        if lib not in names:
            plats = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
            raise NoBinaryError(
                f"FMU '{path}' has no binary for this platform ({lib} is missing; it has binaries for: "
                f"{', '.join(plats) or 'none'}); rebuild the FMU on this platform "
                "(e.g. 'pneumo build-fmu' or fmpy.util.compile_platform_binary for source FMUs)")
        self._dir = tempfile.mkdtemp(prefix="pneumo_fmu_")
        try:
            with zipfile.ZipFile(path) as zf:
                zf.extractall(self._dir)
        except (OSError, zipfile.BadZipFile) as exc:
            shutil.rmtree(self._dir, ignore_errors=True)
            raise CorruptFmuError(f"cannot extract FMU '{path}': {exc}") from None
        self.path = path
        self.md = md
        self.major = major
        self.kind = kind
        self.instance_name = instance_name
        self.tolerance = tolerance
        self._vars = {v.name: v for v in md.modelVariables}
        self._closed = False
        self._instantiated = False
        self._initialized = False
        self._pending: dict[str, float] = {}
        self._setup_args = None
        self._time = 0.0
        self._states: list[FmuState] = []
        self._solver = None
        try:
            self._load(ident)
        except Exception as exc:
            self.close()
            if isinstance(exc, (ValueError, OSError)):
                raise
            raise NoBinaryError(f"cannot load the binary of FMU '{path}': {exc}") from None
        return self

    def _load(self, ident):
        from fmpy.fmi2 import FMU2Model, FMU2Slave
        from fmpy.fmi3 import FMU3Model, FMU3Slave

        cls = {(2, "cs"): FMU2Slave, (2, "me"): FMU2Model, (3, "cs"): FMU3Slave, (3, "me"): FMU3Model}
        token = self.md.guid if self.major == 2 else self.md.instantiationToken
        self._fmu = cls[(self.major, self.kind)](guid=token, unzipDirectory=self._dir, modelIdentifier=ident,
                                                 instanceName=self.instance_name)
        self._dll = self._fmu.dll

    # -- context manager / cleanup -----------------------------------------------------------
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    def close(self) -> None:
        """Free the instance and the saved states, unload the binary and delete the extracted files."""
        if getattr(self, "_closed", True):
            if getattr(self, "_dir", None):
                shutil.rmtree(self._dir, ignore_errors=True)
                self._dir = None
            return
        self._closed = True
        fmu = self._fmu
        try:
            if fmu is not None and self._instantiated:
                for s in self._states:
                    self._free_state(s)
                self._states.clear()
                try:
                    fmu.terminate()
                except Exception:
                    pass
                fmu.freeInstance()
            if fmu is not None:
                fmu.freeLibrary()
        except Exception:
            pass
        finally:
            self._fmu = None
            self._solver = None
            self._instantiated = False
            if self._dir:
                shutil.rmtree(self._dir, ignore_errors=True)
                self._dir = None

    # -- metadata -----------------------------------------------------------------------------
    @property
    def info(self) -> dict:
        def entry(v):
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
            start = v.start
            try:
                start = float(start) if start is not None else None
            except (TypeError, ValueError):
                pass
            return {"unit": unit or "", "description": v.description or "", "start": start}

        mv = self.md.modelVariables
        return {
            "fmi_version": self.md.fmiVersion,
            "kind": self.kind,
            "model_name": self.md.modelName,
            "path": str(self.path),
            "inputs": {v.name: entry(v) for v in mv if v.causality == "input"},
            "outputs": {v.name: entry(v) for v in mv if v.causality == "output"},
            "parameters": {v.name: entry(v) for v in mv if v.causality == "parameter"},
            "can_get_set_state": bool(self._capability("canGetAndSetFMUstate", "canGetAndSetFMUState")),
        }

    def _capability(self, *names):
        iface = self.md.coSimulation if self.kind == "cs" else self.md.modelExchange
        return any(getattr(iface, n, False) for n in names)

    @property
    def time(self) -> float:
        return self._time

    def _var(self, name: str, allowed=None, what="variable"):
        v = self._vars.get(name)
        if v is None or (allowed is not None and v.causality not in allowed):
            pool = sorted(n for n, x in self._vars.items() if allowed is None or x.causality in allowed)
            import difflib

            close = difflib.get_close_matches(name, pool, n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise UnknownVariableError(f"FMU '{self.md.modelName}' has no {what} '{name}'{hint} "
                                       f"(available: {', '.join(pool)})")
        if v.type not in ("Real", "Float64", "Float32"):
            raise FmuUsageError(f"variable '{name}' has type {v.type}; only real variables are supported")
        return v

    def _check_open(self):
        if self._closed:
            raise FmuUsageError("this FmuPlant is closed; open the FMU again")

    # -- raw calls with error mapping ---------------------------------------------------------
    def _call(self, fname, fn, *args):
        from fmpy.fmi1 import FMICallException

        try:
            return fn(*args)
        except FMICallException as exc:
            raise FmuCallError(fname, self._time, str(exc)) from None
        except Exception as exc:
            raise FmuCallError(fname, self._time, f"{type(exc).__name__}: {exc}") from None

    def _set_raw(self, vrs, values):
        if self.major == 2:
            self._call("fmi2SetReal", self._fmu.setReal, list(vrs), list(values))
        else:
            self._call("fmi3SetFloat64", self._fmu.setFloat64, list(vrs), list(values))

    def _get_raw(self, vrs):
        if self.major == 2:
            vals = self._call("fmi2GetReal", self._fmu.getReal, list(vrs))
        else:
            vals = self._call("fmi3GetFloat64", self._fmu.getFloat64, list(vrs))
        return np.asarray(vals, dtype=float)

    # -- configuration ------------------------------------------------------------------------
    def set_parameters(self, values: dict) -> None:
        """Set parameters by name (before or after :meth:`setup`; after it only tunable ones)."""
        self._check_open()
        vs = [(self._var(n, ("parameter",), "parameter"), float(x)) for n, x in dict(values).items()]
        self._apply(vs)

    def set(self, values: dict) -> None:
        """Set inputs or parameters by name."""
        self._check_open()
        vs = [(self._var(n, ("parameter", "input"), "input or parameter"), float(x))
              for n, x in dict(values).items()]
        self._apply(vs)

    def _apply(self, vs):
        if not self._initialized:
            for v, x in vs:
                self._pending[v.name] = x
            if not self._instantiated:
                return
        else:
            for v, _ in vs:
                if v.causality == "parameter" and v.variability not in ("tunable",):
                    raise FmuUsageError(f"parameter '{v.name}' is {v.variability} and can only be set before "
                                        "setup(); pass it to set_parameters() before setup() or to start_values")
        self._set_raw([v.valueReference for v, _ in vs], [x for _, x in vs])
        if self._initialized:
            for v, x in vs:  # remembered for reset()
                self._pending[v.name] = x

    def get(self, names):
        """Current values: one float for a name, an array for a list of names."""
        self._check_open()
        if not self._instantiated:
            raise FmuUsageError("call setup() before get()")
        single = isinstance(names, str)
        lst = [names] if single else list(names)
        vs = [self._var(n) for n in lst]
        vals = self._get_raw([v.valueReference for v in vs])
        _check_finite(vals, lst, "get", self._time)
        return float(vals[0]) if single else vals

    # -- setup --------------------------------------------------------------------------------
    def setup(self, start_time: float = 0.0, start_values: dict | None = None,
              stop_time: float | None = None) -> "FmuPlant":
        """Instantiate and initialise the FMU at ``start_time``.

        ``start_values`` sets parameters, ``<state>_start`` parameters or inputs before
        initialisation (on top of :meth:`set_parameters`).
        """
        self._check_open()
        if self._instantiated:
            raise FmuUsageError("setup() was already called; use reset() to start again")
        sv = dict(start_values or {})
        for n in sv:
            self._var(n, ("parameter", "input"), "parameter or input")
        self._setup_args = (float(start_time), sv, stop_time)
        self._do_setup()
        return self

    def _do_setup(self):
        start_time, sv, stop_time = self._setup_args
        fmu = self._fmu
        for n, x in sv.items():
            self._pending[n] = float(x)
        self._time = start_time
        self._call(f"fmi{self.major}Instantiate", fmu.instantiate)
        self._instantiated = True
        self._initialise(start_time, stop_time)
        self._bind_raw()

    def _initialise(self, start_time, stop_time):
        """Initialisation mode with the pending start values, then ready to step."""
        fmu = self._fmu
        tol = self.tolerance if self.kind == "cs" else None
        if self.major == 2:
            self._call("fmi2SetupExperiment", fmu.setupExperiment, tol, start_time, stop_time)
            self._push_pending()
            self._call("fmi2EnterInitializationMode", fmu.enterInitializationMode)
        else:
            self._push_pending()
            self._call("fmi3EnterInitializationMode", fmu.enterInitializationMode, tol, start_time, stop_time)
        self._push_pending()
        self._call(f"fmi{self.major}ExitInitializationMode", fmu.exitInitializationMode)
        self._initialized = True
        if self.kind == "me":
            self._me_start()

    def _push_pending(self):
        if self._pending:
            names = list(self._pending)
            self._set_raw([self._vars[n].valueReference for n in names], [self._pending[n] for n in names])

    def reset(self, start_values: dict | None = None) -> None:
        """Reset the FMU and initialise it again as in the last :meth:`setup` (same start values,
        parameters set so far kept), with ``start_values`` (parameters, ``<state>_start``, inputs)
        replacing earlier ones: one extracted, instantiated FMU serves many runs."""
        self._check_open()
        if not self._instantiated:
            raise FmuUsageError("call setup() before reset()")
        for n, x in (start_values or {}).items():
            self._var(n, ("parameter", "input"), "parameter or input")
            self._pending[n] = float(x)
        for s in self._states:
            self._free_state(s)
        self._states.clear()
        fmu = self._fmu
        self._call("fmi2Reset" if self.major == 2 else "fmi3Reset", fmu.reset)
        start_time, sv, stop_time = self._setup_args
        self._initialized = False
        self._time = start_time
        self._initialise(start_time, stop_time)

    # -- Model Exchange integration ------------------------------------------------------------
    def _me_start(self):
        """Leave event mode, enter continuous-time mode and create the CVODE solver."""
        fmu = self._fmu
        if self.major == 2:
            while True:
                info = self._call("fmi2NewDiscreteStates", fmu.newDiscreteStates)
                if not info.newDiscreteStatesNeeded:
                    break
            self._call("fmi2EnterContinuousTimeMode", fmu.enterContinuousTimeMode)
        else:
            while True:
                res = self._call("fmi3UpdateDiscreteStates", fmu.updateDiscreteStates)
                if not res[0]:
                    break
            self._call("fmi3EnterContinuousTimeMode", fmu.enterContinuousTimeMode)
        if getattr(self, "_me", None) is None:
            self._me = _MeIntegrator(self)  # CVODE is re-initialised at every step anyway

    # -- raw fast bindings -----------------------------------------------------------------------
    def _bind_raw(self):
        self._native = None  # (major, set, doStep, get) ctypes functions of a CS FMU
        dll = self._dll
        inst = c_void_p(self._fmu.component)
        self._inst = inst
        vrp = POINTER(c_uint)
        dp = POINTER(c_double)
        if self.major == 2:
            setr = dll["fmi2SetReal"]
            getr = dll["fmi2GetReal"]
            for f in (setr, getr):
                f.argtypes = [c_void_p, vrp, c_size_t, dp]
                f.restype = c_int
            self._raw_set = lambda vr, n, buf: setr(inst, vr, n, buf)
            self._raw_get = lambda vr, n, buf: getr(inst, vr, n, buf)
            self._set_name, self._get_name = "fmi2SetReal", "fmi2GetReal"
            if self.kind == "cs":
                ds = dll["fmi2DoStep"]
                ds.argtypes = [c_void_p, c_double, c_double, c_int]
                ds.restype = c_int
                self._raw_dostep = lambda t, h: ds(inst, t, h, 1)
                self._step_name = "fmi2DoStep"
                self._native = (2, setr, ds, getr)
        else:
            setr = dll["fmi3SetFloat64"]
            getr = dll["fmi3GetFloat64"]
            for f in (setr, getr):
                f.argtypes = [c_void_p, vrp, c_size_t, dp, c_size_t]
                f.restype = c_int
            self._raw_set = lambda vr, n, buf: setr(inst, vr, n, buf, n)
            self._raw_get = lambda vr, n, buf: getr(inst, vr, n, buf, n)
            self._set_name, self._get_name = "fmi3SetFloat64", "fmi3GetFloat64"
            if self.kind == "cs":
                ds = dll["fmi3DoStep"]
                ds.argtypes = [c_void_p, c_double, c_double, c_bool, POINTER(c_bool), POINTER(c_bool),
                               POINTER(c_bool), dp]
                ds.restype = c_int
                ev, term, early, last = c_bool(), c_bool(), c_bool(), c_double()
                rev, rterm, rearly, rlast = byref(ev), byref(term), byref(early), byref(last)
                self._term_flag = term
                self._raw_dostep = lambda t, h: ds(inst, t, h, True, rev, rterm, rearly, rlast)
                self._step_name = "fmi3DoStep"
                self._native = (3, setr, ds, getr)
        if self.kind == "me":
            me = self._me
            self._raw_dostep = me.advance
            self._step_name = "CVode"

    # -- stepping -------------------------------------------------------------------------------
    def bind(self, inputs=(), outputs=()) -> "BoundIO":
        """Resolve value references once and return a :class:`BoundIO` for the hot loop."""
        self._check_open()
        if not self._initialized:
            raise FmuUsageError("call setup() before bind()")
        ins = [self._var(n, ("input",), "input") for n in inputs]
        outs = [self._var(n, None, "variable") for n in outputs]
        return BoundIO(self, ins, outs)

    def step(self, h: float) -> None:
        """Advance by ``h`` with the inputs as they are (slow path; see :meth:`bind`)."""
        self._check_open()
        if not self._initialized:
            raise FmuUsageError("call setup() before step()")
        st = self._raw_dostep(self._time, h)
        if st > 1:
            raise FmuCallError(self._step_name, self._time, f"status {_status_text(st)}")
        self._time += h

    # -- FMU state ------------------------------------------------------------------------------
    def get_state(self) -> FmuState:
        """Save the complete FMU state (requires canGetAndSetFMUstate)."""
        self._check_open()
        if not self._initialized:
            raise FmuUsageError("call setup() before get_state()")
        if not self._capability("canGetAndSetFMUstate", "canGetAndSetFMUState"):
            raise FmuUsageError(f"FMU '{self.md.modelName}' cannot save its state "
                                "(canGetAndSetFMUstate is false); use reset() and re-simulate instead")
        fn = self._fmu.getFMUstate if self.major == 2 else self._fmu.getFMUState
        ptr = self._call("fmi2GetFMUstate" if self.major == 2 else "fmi3GetFMUState", fn)
        s = FmuState(ptr, self._time, self)
        self._states.append(s)
        return s

    def set_state(self, state: FmuState) -> None:
        """Restore a state saved with :meth:`get_state` of this plant."""
        self._check_open()
        if not isinstance(state, FmuState) or state._owner is not self or state._ptr is None:
            raise FmuUsageError("set_state() needs a state saved by get_state() of this plant and not freed")
        fn = self._fmu.setFMUstate if self.major == 2 else self._fmu.setFMUState
        self._call("fmi2SetFMUstate" if self.major == 2 else "fmi3SetFMUState", fn, state._ptr)
        self._time = state.time

    def free_state(self, state: FmuState) -> None:
        """Free a saved state early (all are freed on close/reset)."""
        if state in self._states:
            self._states.remove(state)
            self._free_state(state)

    def _free_state(self, s: FmuState):
        if s._ptr is not None and self._fmu is not None:
            try:
                if self.major == 2:
                    self._fmu.freeFMUstate(s._ptr)
                else:
                    self._fmu.freeFMUState(s._ptr)
            except Exception:
                pass
        s._ptr = None


def _check_finite(vals, names, where, t):
    if not np.all(np.isfinite(vals)):
        bad = [n for n, v in zip(names, vals) if not math.isfinite(v)]
        raise FmuCallError(where, t, f"non-finite values of {', '.join(bad)}")


class BoundIO:
    """Fast input/output access with value references resolved once (from :meth:`FmuPlant.bind`)."""

    def __init__(self, plant: FmuPlant, ins, outs):
        self.plant = plant
        self.input_names = [v.name for v in ins]
        self.output_names = [v.name for v in outs]
        self._nu = len(ins)
        self._ny = len(outs)
        self._u_vr = (c_uint * max(self._nu, 1))(*[v.valueReference for v in ins])
        self._y_vr = (c_uint * max(self._ny, 1))(*[v.valueReference for v in outs])
        self._u_buf = (c_double * max(self._nu, 1))()
        self._y_buf = (c_double * max(self._ny, 1))()
        self._u_np = np.ctypeslib.as_array(self._u_buf)[: self._nu]
        self._y_np = np.ctypeslib.as_array(self._y_buf)[: self._ny]
        self._set = plant._raw_set
        self._get = plant._raw_get
        self._dostep = plant._raw_dostep

    def _fail(self, fname, st):
        p = self.plant
        raise FmuCallError(fname, p._time, f"status {_status_text(st)}")

    def step(self, h: float, u=None) -> np.ndarray:
        """Set the inputs to ``u`` (scalar or sequence), advance by ``h``, return the outputs.

        The returned array is preallocated and overwritten by the next call.
        """
        p = self.plant
        if u is not None and self._nu:
            if self._nu == 1 and not hasattr(u, "__len__"):
                self._u_buf[0] = u
            else:
                self._u_np[:] = u
            st = self._set(self._u_vr, self._nu, self._u_buf)
            if st > 1:
                self._fail(p._set_name, st)
        st = self._dostep(p._time, h)
        if st > 1:
            self._fail(p._step_name, st)
        p._time += h
        if self._ny:
            st = self._get(self._y_vr, self._ny, self._y_buf)
            if st > 1:
                self._fail(p._get_name, st)
            s = sum(self._y_buf)
            if s - s != 0.0:
                _check_finite(self._y_np, self.output_names, p._step_name, p._time)
        return self._y_np

    def native(self):
        """Raw handles for compiled callers (a master's fine loop), or ``None`` for ME FMUs.

        Returns ``(major, set_fn, dostep_fn, get_fn, instance, u_vr, y_vr, y_buf)``: the FMU's
        own ctypes functions, its instance pointer, the bound value-reference arrays and the
        output buffer this object returns. A caller that steps the FMU this way must advance
        :attr:`FmuPlant.time` itself (:meth:`advance_time`).
        """
        p = self.plant
        if getattr(p, "_native", None) is None:
            return None
        major, setf, stepf, getf = p._native
        return major, setf, stepf, getf, p._inst, self._u_vr, self._y_vr, self._y_buf

    def advance_time(self, t: float) -> None:
        """Set the plant's time after native stepping (see :meth:`native`)."""
        self.plant._time = t

    def set_inputs(self, u) -> None:
        """Set the bound inputs without stepping."""
        p = self.plant
        self._u_np[:] = u
        st = self._set(self._u_vr, self._nu, self._u_buf)
        if st > 1:
            self._fail(p._set_name, st)

    def read(self) -> np.ndarray:
        """Current values of the bound outputs (preallocated array)."""
        p = self.plant
        if self._ny:
            st = self._get(self._y_vr, self._ny, self._y_buf)
            if st > 1:
                self._fail(p._get_name, st)
            _check_finite(self._y_np, self.output_names, p._get_name, p._time)
        return self._y_np


class _MeIntegrator:
    """CVODE (BDF, dense Newton) between communication points for a Model Exchange FMU.

    The solver is re-initialised at every communication point because the inputs are held
    constant over each step and jump between steps (zero-order hold).
    """

    def __init__(self, plant: FmuPlant):
        from fmpy.sundials import CVodeSolver

        dll = plant._dll
        inst = c_void_p(plant._fmu.component)
        dp = POINTER(c_double)
        self.plant = plant
        if plant.major == 2:
            names = ("fmi2GetContinuousStates", "fmi2SetContinuousStates", "fmi2GetDerivatives",
                     "fmi2GetNominalsOfContinuousStates", "fmi2GetEventIndicators")
            nx = plant.md.numberOfContinuousStates
            nz = plant.md.numberOfEventIndicators or 0
            st = dll["fmi2SetTime"]
            st.argtypes = [c_void_p, c_double]
            cis = dll["fmi2CompletedIntegratorStep"]
            cis.argtypes = [c_void_p, c_int, POINTER(c_int), POINTER(c_int)]
            a, b = c_int(), c_int()
            self._completed = lambda: cis(inst, 1, byref(a), byref(b))
        else:
            names = ("fmi3GetContinuousStates", "fmi3SetContinuousStates", "fmi3GetContinuousStateDerivatives",
                     "fmi3GetNominalsOfContinuousStates", "fmi3GetEventIndicators")
            nx = len(plant.md.derivatives)
            nz = plant.md.numberOfEventIndicators or 0
            st = dll["fmi3SetTime"]
            st.argtypes = [c_void_p, c_double]
            cis = dll["fmi3CompletedIntegratorStep"]
            cis.argtypes = [c_void_p, c_bool, POINTER(c_bool), POINTER(c_bool)]
            a, b = c_bool(), c_bool()
            self._completed = lambda: cis(inst, True, byref(a), byref(b))
        fns = []
        for n in names:
            f = dll[n]
            f.argtypes = [c_void_p, dp, c_size_t]
            f.restype = c_int
            fns.append(f)
        gx, sx, gdx, gnom, gz = fns
        st.restype = c_int
        self.nx, self.nz = nx, nz

        def chk(name, s):
            if s > 1:
                raise FmuCallError(name, plant._time, f"status {_status_text(s)}")

        def get_x(px, n):
            chk(names[0], gx(inst, px, n))

        def set_x(px, n):
            chk(names[1], sx(inst, px, n))

        def get_dx(px, n):
            chk(names[2], gdx(inst, px, n))

        def get_z(pz, n):
            if n:
                chk(names[4], gz(inst, pz, n))

        def get_nom(px, n):
            chk(names[3], gnom(inst, px, n))

        def set_time(t):
            st(inst, t)

        class _NoInput:
            @staticmethod
            def apply(t):
                pass

        self._set_time = set_time
        rtol = plant.tolerance or 1e-12
        self.solver = CVodeSolver(nx=nx, nz=nz, get_x=get_x, set_x=set_x, get_dx=get_dx, get_z=get_z,
                                  get_nominals=get_nom, set_time=set_time, input=_NoInput(),
                                  startTime=plant._time, relativeTolerance=rtol, maxNumSteps=1000000)

    def advance(self, t: float, h: float) -> int:
        s = self.solver
        try:
            s.reset(t)
            s.step(t, t + h)
        except FmuCallError:
            raise
        except Exception as exc:
            raise FmuCallError("CVode", t, str(exc)) from None
        self._set_time(t + h)
        self._completed()
        return 0
