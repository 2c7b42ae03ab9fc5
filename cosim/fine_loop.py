"""The master's fine loop compiled (``cosim/c/fine_loop.[ch]``), for FMU plants, through cffi.

A controller period is 100 plant steps with the analog loop between them; in Python each costs
~4 us of interpreter overhead on top of the FMU's own ~4 us. The C loop calls the FMU's exported
FMI functions directly (and, for Model Exchange FMUs, the compiled integrator of :mod:`fmu.me`)
and does the same arithmetic in the same order as the Python loop of
:mod:`cosim.fine_stepping` (bit-identical, tested). It is compiled at install
(pneumo_cli/prebuild.py) or on first use and cached; without either, :func:`load_library` raises
:class:`common.ccache.CBuildError`. The Python loop runs only where the C loop cannot: in-process
plants and bindings other than one scalar Float64 input with scalar Float64 outputs.

The header is the one declaration of the loop's struct (``pn_fine_loop``): FMPy's function
pointers and instance handle cross as cffi ``void *`` made from FMPy's ctypes objects, the output
buffer as the binding's own ctypes array.
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from common import native

FOLDER = Path(__file__).resolve().parent / "c"
HEADER = FOLDER / "fine_loop.h"
SOURCES = (FOLDER / "fine_loop.c",)


def load_library():
    """``(ffi, lib)`` of the fine loop (built once, cached by source hash).

    Raises
    ------
    common.ccache.CBuildError
        No prebuilt library fits and no C compiler can build one (the message says what to install).
    """
    return native.load("fine_loop", HEADER, SOURCES, what="the master's fine loop")


def _pointer(ffi, obj):
    """A ctypes function, pointer or address (FMPy's handles) as a cffi ``void *``."""
    if obj is None:
        return ffi.NULL
    if not isinstance(obj, int):
        obj = ctypes.cast(obj, ctypes.c_void_p).value
    return ffi.cast("void *", obj or 0)


class NativeBlock:
    """``run(n, h, analog, cmd, kp, vsat, i_dp, extra) -> y`` advancing a bound FMU by ``n`` steps.

    ``extra``: ``None`` or an ``(n, m)`` C-contiguous float array of the values of the inputs bound
    with :meth:`bind_extra` at the start of each step (time tables).
    """

    WHERE = {1: "set input", 2: "step", 3: "get output", 4: "non-finite output", 5: "terminate request"}

    def __init__(self, io, ffi, lib):
        (major, setf, stepf, getf, inst, ctx, style, u_vr, y_vr, y_buf) = io.native()
        self.io = io
        self.ny = ny = len(io.output_names)
        if ny > lib.PN_FINE_MAXY:
            raise ValueError(f"the compiled fine loop reads at most {lib.PN_FINE_MAXY} outputs, the plant "
                             f"binding has {ny}")
        self._ffi, self._run, self._max_extra = ffi, lib.pn_fine_loop_run, lib.PN_FINE_MAXEXTRA
        c = self._c = ffi.new("pn_fine_loop *")
        c.major = major
        c.me = 1 if style == "me" else 0
        c.set_fn, c.step_fn, c.get_fn = _pointer(ffi, setf), _pointer(ffi, stepf), _pointer(ffi, getf)
        c.inst, c.step_ctx = _pointer(ffi, inst), _pointer(ffi, ctx)
        c.u_vr = u_vr[0]
        c.y_vr[0:ny] = list(y_vr[:ny])
        c.ny = ny
        self._ybuf = ffi.from_buffer("double[]", y_buf)   # keeps the binding's buffer alive
        c.y = self._ybuf
        c.t = io.plant.time
        self.y = np.frombuffer(y_buf, dtype=np.float64)[:ny]   # a view, as np.ctypeslib.as_array's
        self._advance_time = io.advance_time
        self._kp = None

    def bind_extra(self, vrs) -> None:
        """Value references of further scalar Float64 inputs set at every step from ``extra``."""
        if len(vrs) > self._max_extra:
            raise ValueError(f"the compiled fine loop drives at most {self._max_extra} time-table inputs, "
                             f"got {len(vrs)}")
        self._c.extra_vr[0:len(vrs)] = list(vrs)
        self._c.n_extra = len(vrs)

    def run(self, n, h, analog, cmd, kp, vsat, i_dp, extra=None):
        self.configure(h, analog, vsat, i_dp)
        return self.run_period(n, cmd, kp, extra)

    def configure(self, h, analog, vsat, i_dp) -> None:
        """The settings that stay the same over a run (fine step [s], analog loop or not, valve
        saturation [V], index of the pressure difference in the outputs): set once, so that
        :meth:`run_period` sets only what changes from period to period."""
        c = self._c
        c.h, c.analog, c.vsat, c.i_dp = h, bool(analog), vsat, i_dp
        self._kp = None

    def run_period(self, n, cmd, kp, extra=None):
        """:meth:`run` with the settings of the last :meth:`configure` (``kp`` [V/Pa]: the analog
        loop's gain, which a timed event may change)."""
        c = self._c
        if kp != self._kp:
            c.kp = self._kp = kp
        if c.n_extra:
            if extra is None or extra.shape != (n, c.n_extra):
                raise ValueError(f"extra must hold {n} x {c.n_extra} time-table values")
            ex = self._ffi.from_buffer("double[]", np.ascontiguousarray(extra, dtype=np.float64))
        else:
            ex = self._ffi.NULL
        st = self._run(c, n, cmd, ex)
        self._advance_time(c.t)
        if st != 0:
            self.raise_status(st, n)
        return self.y

    def native(self) -> tuple[int, int]:
        """``(pn_fine_loop_run, its pn_fine_loop struct)`` as integer addresses, for a compiled
        caller that runs the periods itself (the master's period loop, cosim/period_loop.py)."""
        ffi = self._ffi
        return int(ffi.cast("uintptr_t", self._run)), int(ffi.cast("uintptr_t", self._c))

    def set_gain(self, kp: float) -> None:
        """The analog loop's gain [V/Pa] for the next periods (:meth:`run_period` sets it itself;
        a caller that calls ``pn_fine_loop_run`` from C sets it here)."""
        if kp != self._kp:
            self._c.kp = self._kp = kp

    def sync_time(self) -> None:
        """The plant's time after periods run from C (:meth:`run_period` does it itself)."""
        self._advance_time(self._c.t)

    def raise_status(self, st: int, n: int):
        """Raise the failure of a run of ``n`` steps that returned ``st`` (``RuntimeError``)."""
        c, p = self._c, self.io.plant
        if hasattr(p, "note_status") and not c.me:
            p.note_status(st)  # error/fatal: close() then makes only the calls FMI allows
        what = self.WHERE.get(c.where, "call") if not (c.where == 2 and not c.me) else "doStep"
        if c.where == 5:
            raise RuntimeError(p._call_error("fmi3DoStep", "the FMU requested termination (terminateSimulation)"))
        if c.me and c.where == 2 and getattr(p, "_me", None) is not None:
            raise RuntimeError(p._call_error("Model Exchange integration", p._me.message or f"status {st}"))
        detail = f"FMU {what} failed at t = {c.t:.6g} s (status {st}) after {c.k_done} of {n} fine steps"
        err = p.log.last_error if hasattr(p, "log") else None
        raise RuntimeError(detail + (f"; FMU log: {err}" if err else ""))

    @property
    def last_v(self) -> float:
        return self._c.v


def native_block(io):
    """A :class:`NativeBlock` for ``io`` when its binding allows the compiled loop (an FMU with one
    scalar Float64 input and scalar Float64 outputs), else ``None`` (the Python loop of
    :mod:`cosim.fine_stepping` runs: in-process plants, other bindings).

    Raises
    ------
    common.ccache.CBuildError
        The binding allows it but the loop cannot be built (no prebuilt copy, no C compiler).
    """
    if not hasattr(io, "native") or io.native() is None or len(io.input_names) != 1:
        return None
    ffi, lib = load_library()
    return NativeBlock(io, ffi, lib)
