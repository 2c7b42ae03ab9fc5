"""Compiled Model Exchange integrator (``fmu/c/me_driver.c``) for FMI 2.0 and 3.0 FMUs.

Stiff Rosenbrock methods of the integrator core ``fmu/c/rosenbrock.h`` (the one of the CS FMUs'
solver; RODAS4 by default, the W-method ROS34PW2 with Jacobian reuse) with step-size control and
full event handling (state events located by regula falsi to ``event_tol * max(1, |t|)``, time
events, step events, terminateSimulation), driving the FMU through its own exported functions
(their addresses taken from the ctypes library FMPy loaded, ``fmu.dll``) on the instance FMPy
created::

    fmu = FMU3Model(...); fmu.instantiate(); fmu.enterInitializationMode(); fmu.exitInitializationMode()
    me = MeIntegrator(fmu, 3, nx, nz, autonomous=is_autonomous(md))
    me.start(0.0)
    while ...:
        fmu.setFloat64(...)           # inputs
        me.step(t, h)                 # FMU now at t + h with the final states
        fmu.getFloat64(...)           # outputs

Compiled callers call ``step_address`` (``int pneumo_me_step(void *driver, double t, double h,
int unused)``, a doStep look-alike: 0 ok, 2 terminate, 3 error, 4 fatal) with
``context_address``. The library is built with gcc on first use and cached by a hash of its
sources and flags under ``$PNEUMO_CACHE/kernel`` (or ``~/.cache/pneumo-cosim/kernel``).
"""
from __future__ import annotations

import ctypes
import os
from ctypes import POINTER, c_char_p, c_double, c_int, c_long, c_longlong, c_size_t, c_uint, c_void_p
from pathlib import Path

from .errors import FmuBuildError, FmuCallError, FmuUsageError

__all__ = ["MeIntegrator", "load_library", "is_autonomous", "needs_completed_integrator_step", "OK", "TERMINATE",
           "ERROR", "FATAL", "STAT_NAMES"]

C_DIR = Path(__file__).resolve().parent / "c"
SOURCES = [C_DIR / "me_driver.c", C_DIR / "me_driver.h", C_DIR / "me_kernels.h", C_DIR / "rosenbrock.h"]
#: -ffp-contract=off: no fused multiply-adds on targets with FMA, so that the fixed-size and the
#: generic instances of me_kernels.h give the same bits there too (as they do on plain x86-64)
CFLAGS = ["-O2", "-ffp-contract=off", "-fPIC", "-shared"]

OK, TERMINATE, ERROR, FATAL = 0, 2, 3, 4
#: the methods of fmu/c/rosenbrock.h the driver offers (pneumo_me_set_method numbers)
METHODS = {"rodas4": 0, "ros34pw2": 1, "ros4l": 2, "ra3pw": 3}
ERROR_KINDS = {0: "none", 1: "fmi", 2: "stepsize", 3: "maxsteps", 4: "nonfinite", 5: "usage", 6: "events"}
STAT_NAMES = ("steps", "rejected", "derivatives", "jacobians", "state_events", "time_events",
              "step_events", "root_iterations", "discrete_updates", "calls", "directional_derivatives")

_LIB = None


def _headers_dir() -> Path:
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2FunctionTypes.h").exists() or not (d / "fmi3FunctionTypes.h").exists():
        raise FmuBuildError(f"FMI headers not found in {d}; reinstall fmpy (pip install --force-reinstall fmpy)")
    return d


def load_library() -> ctypes.CDLL:
    """Compile (once, cached by source hash) and load the integrator; FmuBuildError without gcc."""
    global _LIB
    if _LIB is not None:
        return _LIB
    from common.ccache import CBuildError, build_library

    try:
        so = build_library("me_driver", SOURCES, CFLAGS, include_dirs=(_headers_dir(), C_DIR), libs=("-lm",),
                           what="the Model Exchange integrator")
    except CBuildError as exc:
        raise FmuBuildError(str(exc)) from None
    lib = ctypes.CDLL(str(so))
    vp, dp = c_void_p, POINTER(c_double)
    sig = {
        "pneumo_me_function_name": (c_char_p, [c_int, c_int]),
        "pneumo_me_create": (vp, [c_int, vp, vp, c_int, c_int, c_char_p, c_size_t]),
        "pneumo_me_free": (None, [vp]),
        "pneumo_me_set_options": (c_int, [vp, c_double, c_double, c_double, c_long, c_int, c_double, c_int]),
        "pneumo_me_set_directional": (c_int, [vp, POINTER(c_uint), POINTER(c_uint)]),
        "pneumo_me_set_method": (c_int, [vp, c_int, c_int]),
        "pneumo_me_set_fixed_kernels": (c_int, [vp, c_int]),
        "pneumo_me_set_completed_step": (c_int, [vp, c_int]),
        "pneumo_me_start": (c_int, [vp, c_double]),
        "pneumo_me_step": (c_int, [vp, c_double, c_double, c_int]),
        "pneumo_me_message": (c_char_p, [vp]),
        "pneumo_me_error_kind": (c_int, [vp]),
        "pneumo_me_terminated": (c_int, [vp]),
        "pneumo_me_time": (c_double, [vp]),
        "pneumo_me_step_size": (c_double, [vp]),
        "pneumo_me_last_event_time": (c_double, [vp]),
        "pneumo_me_get_x": (None, [vp, dp]),
        "pneumo_me_get_nominals": (None, [vp, dp]),
        "pneumo_me_next_event": (c_int, [vp, dp]),
        "pneumo_me_stats": (None, [vp, POINTER(c_longlong)]),
        "pneumo_me_reset_stats": (None, [vp]),
        "pneumo_me_state_size": (c_size_t, [vp]),
        "pneumo_me_get_state": (c_int, [vp, c_char_p, c_size_t]),
        "pneumo_me_set_state": (c_int, [vp, c_char_p, c_size_t]),
        "pneumo_me_run": (c_int, [vp, POINTER(c_uint), c_size_t, dp, POINTER(c_uint), c_size_t, dp,
                                  c_double, c_double, c_long, POINTER(c_long)]),
    }
    for name, (res, args) in sig.items():
        f = getattr(lib, name)
        f.restype = res
        f.argtypes = args
    _LIB = lib
    return lib


def fmu_functions(lib: ctypes.CDLL, dll, major: int):
    """The table of FMU function addresses that ``pneumo_me_create`` takes.

    Parameters
    ----------
    lib : ctypes.CDLL
        The integrator (:func:`load_library`); ``pneumo_me_function_name`` gives the order.
    dll : ctypes.CDLL
        The FMU's library as ctypes loaded it (FMPy's public ``fmu.dll``); functions are looked
        up in it by name.
    major : 2 or 3
        FMI major version (the names differ).

    Returns
    -------
    ctypes array of c_void_p
        One address per name, NULL (None) where the library lacks the function (the integrator
        names a required one that is missing).
    """
    addrs = []
    i = 0
    while (name := lib.pneumo_me_function_name(int(major), i)) is not None:
        try:
            addrs.append(ctypes.cast(getattr(dll, name.decode()), c_void_p).value)
        except AttributeError:  # ctypes: the library does not export it
            addrs.append(None)
        i += 1
    return (c_void_p * max(len(addrs), 1))(*addrs)


def _description_root(model_description_xml: str | bytes | os.PathLike):
    """The parsed modelDescription.xml of text, an .fmu, an extracted FMU directory or an XML file."""
    import xml.etree.ElementTree as ET
    import zipfile

    src = model_description_xml
    if isinstance(src, bytes):
        text = src
    elif isinstance(src, str) and src.lstrip().startswith("<"):
        text = src.encode()
    else:
        p = Path(src)
        if p.is_dir():
            text = (p / "modelDescription.xml").read_bytes()
        elif zipfile.is_zipfile(p):
            with zipfile.ZipFile(p) as zf:
                text = zf.read("modelDescription.xml")
        else:
            text = p.read_bytes()
    return ET.fromstring(text)


def needs_completed_integrator_step(model_description_xml: str | bytes | os.PathLike) -> bool:
    """True unless the FMU declares that fmiCompletedIntegratorStep need not be called.

    FMI 3.0: ``<ModelExchange needsCompletedIntegratorStep>`` (default ``false``: not needed);
    FMI 2.0: ``<ModelExchange completedIntegratorStepNotNeeded>`` (default ``false``: needed).
    An FMU that needs no call has no step events (FMI 2.0 sec. 3.2.2, FMI 3.0 sec. 3.2.1).
    ``model_description_xml`` as for :func:`is_autonomous`.
    """
    root = _description_root(model_description_xml)
    me = root.find("ModelExchange")
    if me is None:
        return True
    if root.get("fmiVersion", "").startswith("2."):
        return me.get("completedIntegratorStepNotNeeded", "false") not in ("true", "1")
    return me.get("needsCompletedIntegratorStep", "false") in ("true", "1")


def is_autonomous(model_description_xml: str | bytes | os.PathLike) -> bool:
    """True if the FMU declares that no state derivative depends on time.

    ``model_description_xml`` is the text of modelDescription.xml, or the path of an .fmu or of
    an extracted FMU directory / XML file. Every derivative must carry a ``dependencies``
    attribute (absent means "depends on everything known", which includes the independent
    variable) that does not name the independent variable.
    """
    root = _description_root(model_description_xml)
    version = root.get("fmiVersion", "")
    mv = root.find("ModelVariables")
    ms = root.find("ModelStructure")
    if mv is None or ms is None:
        return False
    if version == "2.0":
        variables = list(mv)
        indep = {str(i + 1) for i, v in enumerate(variables) if v.get("causality") == "independent"}
        ders = ms.find("Derivatives")
        entries = list(ders) if ders is not None else []
    else:
        # "" (a missing reference) is never among the split dependencies, as None was not
        indep = {v.get("valueReference", "") for v in mv if v.get("causality") == "independent"}
        entries = ms.findall("ContinuousStateDerivative")
    if not entries:
        return False
    for e in entries:
        dep = e.get("dependencies")
        if dep is None:
            return False
        if indep & set(dep.split()):
            return False
    return True


def _declared_completed_step(fmpy_fmu) -> bool:
    """:func:`needs_completed_integrator_step` of the FMU FMPy extracted (True without a readable
    modelDescription.xml: the call is always allowed)."""
    d = getattr(fmpy_fmu, "unzipDirectory", None)
    if not d or not (Path(d) / "modelDescription.xml").is_file():
        return True
    import xml.etree.ElementTree as ET

    try:
        return needs_completed_integrator_step(d)
    except (OSError, ET.ParseError):  # an unreadable description: make the call, as FMI allows
        return True


class MeIntegrator:
    """Rosenbrock integration + event handling for an instantiated FMPy ``FMU2Model`` / ``FMU3Model``.

    Parameters
    ----------
    fmpy_fmu : FMU2Model or FMU3Model
        Instantiated; :meth:`start` is called after ``exitInitializationMode`` (event mode).
    major : 2 or 3
    nx, nz : int
        Numbers of continuous states and event indicators.
    rtol, atol : float
        Error weights ``atol * nominal_i + rtol * |x_i|`` (nominals from the FMU).
    directional : None or (state_vrs, derivative_vrs)
        Jacobian by fmiGetDirectionalDerivative instead of forward differences.
    autonomous : bool
        The derivatives do not depend on time explicitly (see :func:`is_autonomous`): skip f_t,
        and leave the FMU at the step's start time for the stage evaluations (no SetTime each).
    event_tol : float
        State events are located to ``event_tol * max(1, |t|)`` seconds.
    max_steps : int
        Internal steps allowed per :meth:`step` call.
    h_max : float
        Largest internal step.
    method : str
        One of :data:`METHODS` (fmu/c/rosenbrock.h): ``"rodas4"`` (order 4(3), exact Jacobian every
        step), ``"ros4l"`` (ROS4 L-stable, order 4(3), three derivative evaluations per step),
        ``"ros34pw2"`` / ``"ra3pw"`` (W-methods of order 3(2), any Jacobian approximation).
    jacobian_reuse : int
        Steps a Jacobian is kept for (0: a new one at every step); meant for the W-methods.
    fixed_kernels : bool
        Use the step compiled for this state dimension (``fmu/c/me_kernels.h``, nx <= 8; the
        default) rather than the one for any dimension; both give the same numbers bit for bit,
        the fixed-size one faster. :attr:`fixed_kernel` says which one runs.
    completed_step : bool or None
        Call fmiCompletedIntegratorStep after every accepted step (step events). ``None`` (the
        default): as the FMU's modelDescription.xml in FMPy's ``unzipDirectory`` declares
        (:func:`needs_completed_integrator_step`), and always when there is none to read.
    """

    def __init__(self, fmpy_fmu, major: int, nx: int, nz: int, rtol: float = 1e-8, atol: float = 1e-8,
                 directional=None, autonomous: bool = False, event_tol: float = 1e-12,
                 max_steps: int = 100000, h_max: float = float("inf"), no_set_fmu_state_prior: bool = True,
                 method: str = "rodas4", jacobian_reuse: int = 0, fixed_kernels: bool = True,
                 completed_step: bool | None = None):
        if major not in (2, 3):
            raise FmuUsageError(f"major = {major!r}: use 2 or 3")
        self._lib = lib = load_library()
        self._fmu = fmpy_fmu  # keeps the library and the instance alive
        self._fns = fmu_functions(lib, fmpy_fmu.dll, major)
        inst = fmpy_fmu.component
        if not inst:
            raise FmuUsageError("the FMU is not instantiated; call instantiate() and initialise it first")
        self.major, self.nx, self.nz = int(major), int(nx), int(nz)
        err = ctypes.create_string_buffer(512)
        ptr = lib.pneumo_me_create(self.major, self._fns, inst, self.nx, self.nz, err, len(err))
        if not ptr:
            raise FmuUsageError(f"cannot create the Model Exchange integrator: {err.value.decode(errors='replace')}")
        self._d: c_void_p | None = c_void_p(ptr)  # None once closed
        self._time = float("nan")
        self.terminated = False
        st = lib.pneumo_me_set_options(self._d, rtol, atol, event_tol, int(max_steps), int(bool(autonomous)),
                                       h_max, int(bool(no_set_fmu_state_prior)))
        if st:
            msg = self.message
            self.close()
            raise FmuUsageError(msg)
        if method not in METHODS:
            self.close()
            raise FmuUsageError(f"method = {method!r}: use one of {', '.join(METHODS)}")
        lib.pneumo_me_set_method(self._d, METHODS[method], int(jacobian_reuse))
        #: True when the step compiled for this nx runs (fixed_kernels and nx <= 8)
        self.fixed_kernel = bool(lib.pneumo_me_set_fixed_kernels(self._d, int(bool(fixed_kernels))))
        if completed_step is None:
            completed_step = _declared_completed_step(fmpy_fmu)
        #: fmiCompletedIntegratorStep is called after every accepted step
        self.completed_step = bool(completed_step)
        lib.pneumo_me_set_completed_step(self._d, int(self.completed_step))
        if directional is not None:
            svr, dvr = directional
            if len(svr) != self.nx or len(dvr) != self.nx:
                self.close()
                raise FmuUsageError(f"directional: {len(svr)} state and {len(dvr)} derivative value references "
                                    f"for nx = {self.nx}")
            self._svr = (c_uint * self.nx)(*svr)
            self._dvr = (c_uint * self.nx)(*dvr)
            if lib.pneumo_me_set_directional(self._d, self._svr, self._dvr):
                msg = self.message
                self.close()
                raise FmuUsageError(msg)
        self._step = lib.pneumo_me_step
        self.step_address = ctypes.cast(lib.pneumo_me_step, c_void_p).value
        self.context_address = ptr

    # -- properties --------------------------------------------------------------------------
    @property
    def message(self) -> str:
        if self._d is None:
            return "closed"
        return self._lib.pneumo_me_message(self._d).decode(errors="replace")

    @property
    def time(self) -> float:
        return self._lib.pneumo_me_time(self._d)

    @property
    def step_size(self) -> float:
        """Step size the next internal step starts with (0: to be estimated)."""
        return self._lib.pneumo_me_step_size(self._d)

    @property
    def last_event_time(self) -> float | None:
        """Time of the last event handled (state events: just past the located crossing)."""
        t = self._lib.pneumo_me_last_event_time(self._d)
        return None if t != t else t

    @property
    def states(self):
        import numpy as np

        x = np.empty(self.nx)
        self._lib.pneumo_me_get_x(self._d, x.ctypes.data_as(POINTER(c_double)))
        return x

    @property
    def nominals(self):
        import numpy as np

        x = np.empty(self.nx)
        self._lib.pneumo_me_get_nominals(self._d, x.ctypes.data_as(POINTER(c_double)))
        return x

    @property
    def next_event_time(self) -> float | None:
        t = c_double()
        return t.value if self._lib.pneumo_me_next_event(self._d, ctypes.byref(t)) else None

    @property
    def stats(self) -> dict:
        buf = (c_longlong * len(STAT_NAMES))()
        self._lib.pneumo_me_stats(self._d, buf)
        return dict(zip(STAT_NAMES, (int(v) for v in buf)))

    def reset_stats(self) -> None:
        self._lib.pneumo_me_reset_stats(self._d)

    # -- stepping ----------------------------------------------------------------------------
    def _raise(self, what: str, t: float, code: int):
        kind = ERROR_KINDS.get(self._lib.pneumo_me_error_kind(self._d), "?")
        msg = self.message
        # the driver words an FMI call's failure "fmiN<call> returned <status> at t = ..."
        self.fmi_status = max(getattr(self, "fmi_status", 0), 4 if " returned fatal" in msg else
                              3 if " returned error" in msg else 0)
        raise FmuCallError(what, t, f"{msg} [{kind}, code {code}]")

    def start(self, t0: float) -> None:
        """After fmiExitInitializationMode (or a re-initialisation): event iteration, continuous-time
        mode, states, nominals, event indicators. Raises FmuCallError; sets :attr:`terminated`
        when the FMU asks to terminate during initialisation."""
        self._check()
        st = self._lib.pneumo_me_start(self._d, float(t0))
        self.terminated = bool(self._lib.pneumo_me_terminated(self._d))
        if st == TERMINATE:
            return
        if st:
            self._raise("pneumo_me_start", t0, st)

    def step(self, t: float, h: float) -> int:
        """Advance from ``t`` to ``t + h``; 0, or :data:`TERMINATE` when the FMU asked to terminate
        (:attr:`message` says when). Errors raise FmuCallError with the integrator's message."""
        st = self._step(self._d, t, h, 0)
        if st:
            if st == TERMINATE:
                self.terminated = True
                return st
            self._raise("pneumo_me_step", t, st)
        return 0

    def run(self, t0: float, h: float, u, u_vrs, y_vrs):
        """``len(u)`` fine steps from ``t0`` in C: before step k set the inputs ``u_vrs`` to ``u[k]``
        (fmi2SetReal / fmi3SetFloat64), after it read ``y_vrs`` into row k of the returned array.
        Stops early (fewer rows) when the FMU asks to terminate; errors raise FmuCallError."""
        import numpy as np

        u = np.ascontiguousarray(np.asarray(u, dtype=float).reshape(len(u), -1) if len(u_vrs) else
                                 np.zeros((len(u), 0)))
        n, nu = u.shape[0], len(u_vrs)
        if nu and u.shape[1] != nu:
            raise FmuUsageError(f"u has {u.shape[1]} columns for {nu} input value references")
        ny = len(y_vrs)
        Y = np.zeros((n, ny))
        uvr = (c_uint * max(nu, 1))(*u_vrs)
        yvr = (c_uint * max(ny, 1))(*y_vrs)
        done = c_long()
        dp = POINTER(c_double)
        st = self._lib.pneumo_me_run(self._d, uvr, nu, u.ctypes.data_as(dp), yvr, ny,
                                     Y.ctypes.data_as(dp), float(t0), float(h), n, ctypes.byref(done))
        if st == TERMINATE:
            self.terminated = True
            return Y[: done.value]
        if st:
            self._raise("pneumo_me_run", t0 + done.value * h, st)
        return Y

    # -- state -------------------------------------------------------------------------------
    def get_state(self) -> bytes:
        """The driver's own state (time, step size, states, nominals, indicators, next event time);
        pair it with fmiGetFMUState."""
        self._check()
        n = self._lib.pneumo_me_state_size(self._d)
        buf = ctypes.create_string_buffer(n)
        self._lib.pneumo_me_get_state(self._d, buf, n)
        return buf.raw

    def set_state(self, state: bytes) -> None:
        self._check()
        state = bytes(state)
        if self._lib.pneumo_me_set_state(self._d, state, len(state)):
            raise FmuUsageError(self.message)
        self.terminated = bool(self._lib.pneumo_me_terminated(self._d))

    def _check(self):
        if self._d is None:
            raise FmuUsageError("this MeIntegrator is closed")

    def close(self) -> None:
        d, self._d = getattr(self, "_d", None), None
        if d is not None:
            self._lib.pneumo_me_free(d)
        self.step_address = self.context_address = 0

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
