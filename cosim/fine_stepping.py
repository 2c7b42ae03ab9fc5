"""The plant's advance over one controller period: ``fine_ratio`` fine steps of ``h = T / fine_ratio``.

At every fine step the analog pressure loop (eq. 8) computes the valve voltage from the pressure
difference at the start of the step (a plant with ``input_kind = "command"`` gets the D/A voltage
itself), the time-table inputs of ``plant.inputs`` are set, and the plant does one step. The
compiled loop of :mod:`cosim.fine_loop` does this for FMU plants whose binding allows it (one scalar
Float64 input, scalar Float64 outputs); the Python loop here runs for in-process plants and other
bindings, and is the compiled loop's oracle (``native=False``; bit-identical, tested).
"""
from __future__ import annotations

import numpy as np

from controller import PressureLoop

#: the compiled fine loop runs at most this many plant steps per call, so that Ctrl-C (handled
#: between calls) ends a run within well under a second even with a huge ``rates.fine_ratio``
FINE_CHUNK = 2000


class FineStepper:
    """``advance(y, t, cmd, kp) -> y``: the plant outputs after one controller period from ``t``.

    ``io``: the plant's binding of its driven input and mapped outputs; ``tables``: ``[(input
    name, TimeTable)]`` of further inputs; ``valve_input``: close the analog loop (``cmd`` is the
    pressure-difference command ``dp_d``, output 1 of ``io`` the pressure difference) or not
    (``cmd`` is the D/A voltage). :attr:`v` is the valve voltage of the last fine step.
    """

    def __init__(self, plant, io, tables: list, fine_ratio: int, h: float, valve_input: bool, vs: float,
                 native: bool = True):
        from .fine_loop import native_block

        self.step = io.step
        self.N, self.h = fine_ratio, h
        self.valve_input, self.vs = valve_input, vs
        self.tables = [tab for _, tab in tables]
        self.fine_t = np.arange(fine_ratio) * h
        self.blk = native_block(io) if native else None
        self.xio = plant.bind([n for n, _ in tables], []) if tables else None
        if self.xio is not None and self.blk is not None:
            if self.xio.native() is None:
                self.blk = None  # a Float32 or array table input: the Python loop sets it
            else:
                self.blk.bind_extra(self.xio.input_value_references())
        self._one_call = False   # the common case: the compiled loop, no time tables, one chunk
        if self.blk is not None:
            self.blk.configure(h, valve_input, vs, 1)
            self._one_call = not self.tables and fine_ratio <= FINE_CHUNK
        self.ploop: PressureLoop | None = None
        self.v = 0.0

    def start(self, kp) -> "FineStepper":
        """The analog loop's gain at the start (a change by a timed event is picked up by :meth:`advance`)."""
        self.ploop = PressureLoop(kp, self.vs) if self.valve_input else None
        return self

    @property
    def compiled(self) -> bool:
        return self.blk is not None

    def advance(self, y, t: float, cmd: float, kp):
        """Advance from ``t`` with ``y`` the outputs at ``t``; returns the outputs at ``t + T``."""
        N, h, blk = self.N, self.h, self.blk
        if self._one_call and blk is not None:
            y = blk.run_period(N, cmd, kp or 0.0)
            self.v = blk.last_v
            return y
        extra = np.ascontiguousarray(np.hstack([tab(t + self.fine_t) for tab in self.tables])) if self.tables else None
        if blk is not None:
            if N <= FINE_CHUNK:
                y = blk.run_period(N, cmd, kp or 0.0, extra)
            else:
                for k0 in range(0, N, FINE_CHUNK):
                    nk = min(FINE_CHUNK, N - k0)
                    y = blk.run_period(nk, cmd, kp or 0.0, extra if extra is None else extra[k0:k0 + nk])
            self.v = blk.last_v
            return y
        step, xio = self.step, self.xio
        if self.valve_input:
            # start() made the loop (valve_input); a timed event may have changed its gain since
            if self.ploop is None or self.ploop.kp != kp:
                self.ploop = PressureLoop(kp, self.vs)
            ploop = self.ploop
            for k in range(N):
                v = ploop.voltage(cmd, y[1])   # eq. 8
                if extra is not None and xio is not None:  # tables given: __init__ bound their inputs
                    xio.set_inputs(extra[k])
                y = step(h, (v,))
            self.v = v
        else:
            self.v = cmd
            for k in range(N):
                if extra is not None and xio is not None:  # tables given: __init__ bound their inputs
                    xio.set_inputs(extra[k])
                y = step(h, (cmd,))
        return y
