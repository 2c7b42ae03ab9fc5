"""Uniform plant interface over FMPy: any FMI 2.0 or 3.0 FMU, Co-Simulation or Model Exchange.

::

    plant = FmuPlant.open("plant.fmu", kind=None, fmi_version=None)  # checks the archive
    plant.info                                   # version, interface, model identifier, variables
    plant.set_parameters({"p_supply": 7e5})      # unknown names -> UnknownVariableError (a ValueError)
    plant.setup(start_time=0.0, start_values={"p_a_start": 5e5, "A": [0, 1, -4, -0.8]})
    io = plant.bind(inputs=["u_valve"], outputs=["dp", "beta", "y[2]"])
    y = io.step(1 / 9100, [0.1])                 # set inputs, advance, return outputs (preallocated)
    s = plant.get_state(); plant.set_state(s); plant.reset(); plant.close()

The pieces, one module each (FMPy's layout): :mod:`fmu.archive` (archive checks, model
description, choice of interface), :mod:`fmu.variables` (names, FMI 3 arrays and structural
parameters, types), :mod:`fmu.fmi2` / :mod:`fmu.fmi3` (the calls of each version),
:mod:`fmu.me` (the compiled Model Exchange integrator with event handling), :mod:`fmu.bound`
(the hot path) and :mod:`fmu.fmulog` (the FMU's log messages).

``kind`` and ``fmi_version`` are honoured as given; asking for what the FMU lacks is an error that
names what it has. Model Exchange FMUs are integrated by :class:`fmu.me.MeIntegrator` (a
Rosenbrock W-method in C calling the FMU's functions directly, with state, time and step events).
"""
from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from .archive import check_archive, check_binary, extract, offered, read_description, remove_extracted, select_interface
from .bound import BoundIO, status_text
from .errors import FmuCallError, FmuUsageError, NoBinaryError
from .fmulog import FmuLog
from .variables import Variables, start_values, what_it_is

if TYPE_CHECKING:
    from .fmi2 import Fmi2
    from .fmi3 import Fmi3
    from .me import MeIntegrator

__all__ = ["FmuPlant", "BoundIO", "FmuState", "check_archive"]

#: relative tolerance of the Model Exchange integrator on the nominal-scaled states
ME_RTOL = 1e-8
#: the Model Exchange method: ROS34PW2, a W-method (order 3 with any Jacobian approximation), so
#: the finite-difference Jacobian can be kept over several steps: 4.3 derivative evaluations per
#: 1/9100 s step against 12 for RODAS4 with a fresh Jacobian, at the same accuracy (bench_me.py)
ME_METHOD = "ros34pw2"
#: steps a Jacobian is kept (recomputed earlier after a rejected step or an event)
ME_JACOBIAN_REUSE = 20


#: FMU instances left alone after fmiFatal, with their callbacks (never freed: FMI forbids the call)
_LEAKED: list = []


def _what(v) -> str:
    return what_it_is(v.causality, v.variability, v.initial)


class FmuState:
    """Opaque saved FMU state (from :meth:`FmuPlant.get_state`)."""

    __slots__ = ("_ptr", "time", "_owner", "_me", "__weakref__")

    def __init__(self, ptr, time, owner, me=None):
        self._ptr = ptr
        self.time = time
        self._owner = owner
        self._me = me

    def __repr__(self):
        return f"<FmuState t={self.time:.6g}>"


class FmuPlant:
    """A plant simulated by an FMU; create with :meth:`open`."""

    def __init__(self, path: Path, md, major: int, kind: str, ident: str, extracted: str,
                 instance_name: str = "plant", tolerance: float | None = None,
                 log: FmuLog | str | os.PathLike | None = None, logging_on: bool = False):
        """The FMU ``path`` checked and extracted into ``extracted`` by :meth:`open` (use that):
        its description ``md``, FMI version ``major``, interface ``kind`` and model identifier
        ``ident``; loads the binary (the other arguments: :meth:`open`'s)."""
        self._worst_status = 0
        self._closed = True   # until every attribute is set: close() then only removes the files
        self._dir: str | None = extracted
        self.path = path
        self.md = md
        self.major = major
        self.kind = kind
        self.model_identifier = ident
        self.instance_name = instance_name
        self.tolerance = tolerance
        self.logging_on = bool(logging_on)
        self.log = log if isinstance(log, FmuLog) else FmuLog(log)
        self.vars = Variables(md, major)
        self._instantiated = False
        self._initialized = False
        self._pending: dict[str, object] = {}
        self._structural: dict[str, int] = {}
        self._setup_args: tuple[float, float | None] | None = None
        self._time = 0.0
        self._states: list[FmuState] = []
        self._me: MeIntegrator | None = None
        self._native_step: tuple | None = None
        # the step of the interface in use (fmiDoStep, or the ME integrator's): (t, h) -> status
        self._raw_dostep: Callable[[float, float], int] | None = None
        self._step_name = ""
        self._calls: Fmi2 | Fmi3 | None = None
        self._closed = False
        try:
            from .fmi2 import Fmi2
            from .fmi3 import Fmi3

            self._calls = (Fmi2 if major == 2 else Fmi3)(md, extracted, ident, kind, instance_name, self.log)
        except Exception as exc:
            self.close()
            if isinstance(exc, (ValueError, OSError)):
                raise
            raise NoBinaryError(f"cannot load the binary of FMU '{path}': {exc}") from None

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | os.PathLike, instance_name: str = "plant", kind: str | None = None,
             fmi_version: int | None = None, validate: bool = True, tolerance: float | None = None,
             log: FmuLog | str | os.PathLike | None = None, logging_on: bool = False) -> "FmuPlant":
        """Check and extract the FMU at ``path`` and load its binary.

        Parameters
        ----------
        kind : "cs", "me" or None
            The interface to use; None: Co-Simulation when offered, else Model Exchange.
        fmi_version : 2, 3 or None
            When given, the FMU must be of this version.
        validate : bool
            Validate modelDescription.xml against the FMI schema.
        tolerance : float, optional
            Relative tolerance of the Model Exchange integrator (default :data:`ME_RTOL`); for
            Co-Simulation FMUs it is passed to the FMU at initialisation when given.
        log : FmuLog, path or None
            Where the FMU's log messages go (kept in memory in any case, never printed).
        logging_on : bool
            The FMU's debug logging (``loggingOn`` at instantiation); errors are logged anyway by
            most FMUs.
        """
        path = Path(path)
        names = check_archive(path)
        md = read_description(path, validate)
        major, kind, ident = select_interface(md, path, kind, fmi_version)
        check_binary(path, names, major, ident)
        return cls(path, md, major, kind, ident, extract(path), instance_name, tolerance, log, logging_on)

    @property
    def fmpy(self):
        """The FMPy object (FMU2Model/FMU2Slave/FMU3Model/FMU3Slave) for calls this class lacks."""
        return self._calls.fmu if self._calls is not None else None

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
                remove_extracted(self._dir)
                self._dir = None
            return
        self._closed = True
        calls = self._calls
        self.note_status(getattr(self._me, "fmi_status", 0))
        if self._worst_status >= 4:
            # fmiFatal: FMI forbids every further call to the FMU (not even terminate or freeInstance,
            # which crash some FMUs, as FMPy's default teardown shows); the instance and the library
            # stay in memory until the process ends
            self.log.add("pneumo", 1, "", "the FMU returned fmiFatal; no further FMI calls are made "
                         "(the instance is not freed and the binary stays loaded)")
            _LEAKED.append((calls, self._me, list(self._states)))  # ctypes callbacks must outlive the instance
            self._states.clear()
            self._me = None
            self._native_step = None
            self._raw_dostep = None
            self._instantiated = False
            self._calls = None
            self.log.close()
            if self._dir:
                remove_extracted(self._dir)
                self._dir = None
            return
        error = self._worst_status == 3
        # Order: saved states, terminate, free the instance, the ME integrator (it holds the
        # instance and the library), then unload the library exactly once, and only after the
        # instance is freed (a failed free keeps it loaded: an instance may still call into it).
        freed = not self._instantiated
        try:
            if calls is not None and self._instantiated:
                # after fmiError only fmiFreeInstance (and reset/get) are allowed: no terminate,
                # and the saved states go with the instance
                if not error:
                    for s in self._states:
                        self._free_state(s)
                self._states.clear()
                if not error:
                    try:
                        calls.terminate()
                    except Exception:
                        pass
                calls.free()
                freed = True
        except Exception:
            pass
        try:
            if self._me is not None:
                self._me.close()
            if calls is not None and freed:
                calls.unload()
        except Exception:
            pass
        finally:
            self._me = None
            self._native_step = None
            self._raw_dostep = None
            self._instantiated = False
            self.log.close()
            if freed:
                self._calls = None
            if self._dir:
                remove_extracted(self._dir)  # the mapped library stays usable after unlinking
                self._dir = None

    # -- metadata -----------------------------------------------------------------------------
    @property
    def info(self) -> dict:
        """Version, interface, identifier and the inputs, outputs and parameters by name."""
        def entry(v):
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
            st = start_values(v)
            shape = list(self.vars.shape(v))
            start = (st[0] if st and not shape else st) if st is not None else v.start
            return {"unit": unit or "", "description": v.description or "", "start": start,
                    "type": v.type, "shape": shape, "variability": v.variability}

        mv = self.md.modelVariables
        return {
            "fmi_version": self.md.fmiVersion,
            "kind": self.kind,
            "interfaces": offered(self.md),
            "model_identifier": self.model_identifier,
            "model_name": self.md.modelName,
            "path": str(self.path),
            "inputs": {v.name: entry(v) for v in mv if v.causality == "input"},
            "outputs": {v.name: entry(v) for v in mv if v.causality == "output"},
            "parameters": {v.name: entry(v) for v in mv if v.causality == "parameter"},
            "structural_parameters": {v.name: entry(v) for v in mv if v.causality == "structuralParameter"},
            "can_get_set_state": bool(self._capability("canGetAndSetFMUstate", "canGetAndSetFMUState")),
        }

    def _capability(self, *names):
        iface = self.md.coSimulation if self.kind == "cs" else self.md.modelExchange
        return any(getattr(iface, n, False) for n in names)

    @property
    def time(self) -> float:
        return self._time

    @property
    def me_stats(self) -> dict:
        """Statistics of the Model Exchange integrator (empty for Co-Simulation)."""
        return dict(self._me.stats) if self._me is not None else {}

    def _check_open(self):
        if self._closed:
            raise FmuUsageError("this FmuPlant is closed; open the FMU again")

    @property
    def _fmi(self) -> Fmi2 | Fmi3:
        """The FMI call layer of the loaded binary (none once closed)."""
        calls = self._calls
        if calls is None:
            raise FmuUsageError("this FmuPlant is closed; open the FMU again")
        return calls

    # -- calls with error mapping -------------------------------------------------------------
    def note_status(self, st) -> None:
        """Record an FMI status a call returned: after ``error`` (3) the instance may only be freed,
        after ``fatal`` (4) no further call is allowed at all (:meth:`close` honours both)."""
        try:
            st = int(st)
        except (TypeError, ValueError):
            return
        if 3 <= st <= 4 and st > self._worst_status:
            self._worst_status = st

    @property
    def failed_status(self) -> int:
        """The worst error status seen: 0 (none), 3 (error) or 4 (fatal)."""
        return self._worst_status

    def _call_error(self, fname: str, detail: str, status: int | None = None) -> FmuCallError:
        if status is not None:
            self.note_status(status)
        err = self.log.last_error
        if err and err not in detail:
            detail = f"{detail}; FMU log: {err}"
        return FmuCallError(fname, self._time, detail)

    def _call(self, fname, fn, *args, **kw):
        from fmpy.fmi1 import FMICallException

        try:
            return fn(*args, **kw)
        except FMICallException as exc:
            raise self._call_error(fname, str(exc), getattr(exc, "status", None)) from None
        except (FmuUsageError, FmuCallError):
            raise
        except Exception as exc:
            raise self._call_error(fname, f"{type(exc).__name__}: {exc}") from None

    def _termination_text(self) -> str:
        msg = self._me.message if self._me is not None else ""
        return msg or "the FMU requested termination (terminateSimulation)"

    def _terminated(self) -> bool:
        if self._me is not None:
            return bool(self._me.terminated)
        flag = getattr(self._calls, "terminate_flag", None)
        return bool(flag.value) if flag is not None else False

    # -- configuration ------------------------------------------------------------------------
    def set_parameters(self, values: dict) -> None:
        """Set parameters (and FMI 3 structural parameters) by name; arrays as flat row-major lists.

        Before :meth:`setup` every parameter; after it only tunable ones.
        """
        self._apply(values, ("parameter", "structuralParameter"), "parameter")

    def set(self, values: dict) -> None:
        """Set variables by name: before :meth:`setup` every variable FMI lets one set before
        initialisation (parameters, inputs, states and outputs with ``initial="exact"/"approx"``,
        see :func:`fmu.variables.settable_before_init`); after it inputs and tunable parameters."""
        self._apply(values, "settable", "variable")

    def _apply(self, values, allowed, what):
        self._check_open()
        items = []
        for name, x in dict(values).items():
            if allowed == "settable":
                v = self.vars.start_variable(name, "set")
                if self._initialized and v.causality not in ("input", "parameter", "structuralParameter"):
                    raise FmuUsageError(f"'{name}' is {_what(v)}: a start value, which can only be set "
                                        "before setup() (pass it in start_values, or to reset())")
            else:
                v = self.vars.variable(name, allowed, what)
            if v.causality == "structuralParameter":
                if self._initialized:
                    raise FmuUsageError(f"structural parameter '{name}' can only be set before setup() "
                                        "(it changes the sizes of the FMU's arrays)")
                self._structural[name] = self.vars.structural_value(v, x, "set")
                self.vars.structural[name] = self._structural[name]  # shapes follow at once
                continue
            self.vars.check_real(v)
            if not getattr(v, "dimensions", None):
                self.vars.values_for(v, x, "set")  # arrays are checked at setup, when shapes are known
            if self._initialized and v.causality == "parameter" and v.variability != "tunable":
                raise FmuUsageError(f"parameter '{v.name}' is {v.variability} and can only be set before "
                                    "setup(); pass it to set_parameters() before setup() or to start_values")
            items.append((v, x))
        for v, x in items:
            self._pending[v.name] = x
        if self._initialized and items:
            self._set_now([v.name for v, _ in items])

    def _set_now(self, names):
        refs = []
        for n in names:
            v = self.vars.by_name[n]
            r = self.vars.resolve(v.name, element=False)
            refs.append((r, self.vars.values_for(v, self._pending[n], "value")))
        if refs:
            self._call(self._fmi.name("Set"), self._fmi.set_values, refs)

    def get(self, names):
        """Current values: one float (or list for an array) for a name, a list for a list of names."""
        self._check_open()
        if not self._instantiated:
            raise FmuUsageError("call setup() before get()")
        import numpy as np

        single = isinstance(names, str)
        lst = [names] if single else list(names)
        refs = [self.vars.resolve(n) for n in lst]
        whole = [self.vars.resolve(r.var.name, element=False) for r in refs]
        vals = self._call(self._fmi.name("Get"), self._fmi.get_values, whole)
        out = []
        for r, vs in zip(refs, vals):
            if r.offset is not None:
                out.append(vs[r.offset])
            elif r.size == 1 and not self.vars.shape(r.var):
                out.append(vs[0])
            else:
                out.append(list(vs))
        for n, x in zip(lst, out):
            if not np.all(np.isfinite(x)):
                raise self._call_error("get", f"non-finite value of {n}")
        return out[0] if single else out

    # -- setup --------------------------------------------------------------------------------
    def setup(self, start_time: float = 0.0, start_values: dict | None = None,
              stop_time: float | None = None) -> "FmuPlant":
        """Instantiate and initialise the FMU at ``start_time``.

        ``start_values`` sets structural parameters (in configuration mode), parameters,
        ``<state>_start`` parameters or inputs before initialisation (on top of
        :meth:`set_parameters`); arrays as flat row-major lists.
        """
        self._check_open()
        if self._instantiated:
            raise FmuUsageError("setup() was already called; use reset() to start again")
        sv = dict(start_values or {})
        self.set(sv)
        self._setup_args = (float(start_time), stop_time)
        self._time = float(start_time)
        self._call(self._fmi.name("Instantiate"), self._fmi.instantiate, self.logging_on)
        self._instantiated = True
        self._initialise()
        return self

    def _pending_refs(self):
        """The pending values checked against the shapes the structural parameters give."""
        self.vars.structural = dict(self._structural)
        out = []
        for n, x in self._pending.items():
            v = self.vars.by_name[n]
            r = self.vars.resolve(n, element=False)
            out.append((r, self.vars.values_for(v, x, "start value")))
        return out

    def _initialise(self):
        assert self._setup_args is not None  # setup() set them
        start_time, stop_time = self._setup_args
        calls = self._fmi
        tol = self.tolerance if self.kind == "cs" else None
        if self._structural:
            structural = [(self.vars.by_name[n], x) for n, x in self._structural.items()]
            self._call("fmi3 configuration mode", calls.configure, structural)
        refs = self._pending_refs()
        # initial="approx" values only before EnterInitializationMode (FMI: iteration start values)
        in_init = [(r, vs) for r, vs in refs if r.var.initial != "approx"]
        pushes = [refs, in_init]

        def push():
            batch = pushes.pop(0) if pushes else in_init
            if batch:
                calls.set_values(batch)

        self._call(calls.name("EnterInitializationMode"), calls.initialise, start_time, stop_time, tol, push)
        self._initialized = True
        if self.kind == "me":
            me = self._me_start(start_time)
            self._native_step = (me.step_address, me.context_address, "me")
            self._raw_dostep = me.step
            self._step_name = "Model Exchange integration"
        else:
            fn, cfn = calls.raw_dostep()
            import ctypes

            self._native_step = (ctypes.cast(cfn, ctypes.c_void_p).value, None, "cs")
            self._raw_dostep = fn
            self._step_name = calls.name("DoStep")

    def set_in_event_mode(self, setter) -> None:
        """Model Exchange: run ``setter`` (which sets discrete inputs) in event mode, then restart
        the integrator from the event (event iteration, continuous-time mode, states re-read)."""
        calls = self._fmi
        self._call(calls.name("EnterEventMode"), calls.fmu.enterEventMode)
        setter()
        self._me_start(self._time)

    def _me_start(self, t0) -> MeIntegrator:
        """Start (or restart after an event) the Model Exchange integrator at ``t0`` [s]."""
        from .me import MeIntegrator

        md, fmu = self.md, self._fmi.fmu
        if self.major == 2:
            nx = md.numberOfContinuousStates
        else:
            try:
                nx = int(fmu.getNumberOfContinuousStates())
            except Exception:  # noqa: BLE001 - older FMUs: count the declared derivatives
                nx = sum(self.vars.size(d.variable) for d in md.derivatives)
        nz = md.numberOfEventIndicators or 0
        if self.major == 3:
            try:
                nz = int(fmu.getNumberOfEventIndicators())
            except Exception:  # noqa: BLE001
                pass
        me = self._me
        if me is None:
            from .me import is_autonomous

            # FMI 2 cannot declare a dependency on time, so only FMI 3 derivatives that declare
            # their dependencies without the independent variable skip the f_t term
            autonomous = self.major == 3 and self._dir is not None and is_autonomous(self._dir)
            me = self._me = MeIntegrator(fmu, self.major, nx, nz, rtol=self.tolerance or ME_RTOL,
                                         atol=self.tolerance or ME_RTOL, autonomous=autonomous,
                                         method=ME_METHOD, jacobian_reuse=ME_JACOBIAN_REUSE)
        try:
            me.start(t0)
        except FmuCallError as exc:
            raise self._call_error(exc.function, str(exc).split(": ", 1)[-1]) from None
        return me

    def reset(self, start_values: dict | None = None) -> None:
        """Reset the FMU and initialise it again as in the last :meth:`setup` (start values and
        parameters set so far kept), with ``start_values`` replacing earlier ones."""
        self._check_open()
        if not self._instantiated:
            raise FmuUsageError("call setup() before reset()")
        self.note_status(getattr(self._me, "fmi_status", 0))
        if self._worst_status >= 4:
            raise FmuUsageError("the FMU returned fmiFatal, after which FMI allows no call (not even reset); "
                                "close this plant and open the FMU again")
        if self._worst_status < 3:  # after fmiError the saved states go with the reset instance
            for s in self._states:
                self._free_state(s)
        self._states.clear()
        self._initialized = False
        self.set(dict(start_values or {}))
        self._call(self._fmi.name("Reset"), self._fmi.reset)
        self._worst_status = 0  # fmiReset after fmiError is allowed and starts afresh
        if self._me is not None:
            self._me.fmi_status = 0
        assert self._setup_args is not None  # instantiated: setup() set them
        self._time = self._setup_args[0]
        self._initialise()

    # -- stepping -------------------------------------------------------------------------------
    def bind(self, inputs=(), outputs=()) -> BoundIO:
        """Resolve names once (``y[2]`` for array elements) and return a :class:`BoundIO`."""
        self._check_open()
        if not self._initialized:
            raise FmuUsageError("call setup() before bind()")
        ins = [self.vars.resolve(n, ("input",), "input") for n in inputs]
        outs = [self.vars.resolve(n, None, "variable") for n in outputs]
        for r in ins + outs:
            if r.offset is None and r.size != 1:
                shape = self.vars.shape(r.var)
                raise FmuUsageError(f"'{r.name}' is an array of shape {'x'.join(map(str, shape))}; name one element, "
                                    f"e.g. '{r.name}[{', '.join('1' for _ in shape)}]' (1-based, row-major)")
        return BoundIO(self, ins, outs)

    def step(self, h: float) -> None:
        """Advance by ``h`` with the inputs as they are (slow path; see :meth:`bind`)."""
        self._check_open()
        if not self._initialized:
            raise FmuUsageError("call setup() before step()")
        assert self._raw_dostep is not None  # initialised: _initialise() set it
        st = self._raw_dostep(self._time, h)
        if st > 1 or (st and self._terminated()):
            raise self._call_error(self._step_name, self._termination_text() if self._terminated()
                                   else f"status {status_text(st)}")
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
        ptr = self._call(self._fmi.name("GetFMUstate"), self._fmi.get_state)
        s = FmuState(ptr, self._time, self, self._me.get_state() if self._me is not None else None)
        self._states.append(s)
        return s

    def set_state(self, state: FmuState) -> None:
        """Restore a state saved with :meth:`get_state` of this plant."""
        self._check_open()
        if not isinstance(state, FmuState) or state._owner is not self or state._ptr is None:
            raise FmuUsageError("set_state() needs a state saved by get_state() of this plant and not freed")
        self._call(self._fmi.name("SetFMUstate"), self._fmi.set_state, state._ptr)
        if self._me is not None and state._me is not None:
            self._me.set_state(state._me)
        self._time = state.time

    def free_state(self, state: FmuState) -> None:
        """Free a saved state early (all are freed on close/reset)."""
        if state in self._states:
            self._states.remove(state)
            self._free_state(state)

    def _free_state(self, s: FmuState):
        if s._ptr is not None and self._calls is not None:
            try:
                self._calls.free_state(s._ptr)
            except Exception:
                pass
        s._ptr = None
