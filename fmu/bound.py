"""Bound inputs and outputs: the hot path of a plant, value references resolved once.

``BoundIO.step(h, u)`` sets the inputs, advances the plant and returns the outputs with the FMU's
own C functions called through ctypes on preallocated buffers. Outputs may be FMI 3 array elements
(``y[2]``) and Float32 variables: they are read per type into one buffer per type and gathered
into the returned array (the common case, scalar Float64 only, returns the FMU's buffer itself).
"""
from __future__ import annotations

import math
from ctypes import c_double, c_float, c_uint

import numpy as np

from .errors import FmuUsageError

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]


def status_text(st: int) -> str:
    return _STATUS[st] if 0 <= st < len(_STATUS) else f"illegal status {st}"


class _Group:
    """Variables of one type read or written with one call; ``discrete``: inputs of discrete
    variables (Model Exchange sets them in event mode), :attr:`last` their last values set."""

    def __init__(self, calls, type_, refs, discrete: bool = False):
        vrs = []
        sizes = {}
        for r in refs:
            if r.vr not in sizes:
                vrs.append(r.vr)
                sizes[r.vr] = r.size
        self.type = type_
        self.discrete = discrete
        self.last: tuple | None = None
        self.n_vr = len(vrs)
        self.n_values = sum(sizes.values())
        self.vr = (c_uint * max(self.n_vr, 1))(*vrs)
        ct, dtype = (c_double, "f8") if type_ == "Float64" else (c_float, "f4")
        self.buf = (ct * max(self.n_values, 1))()
        # a view of the buffer (np.ctypeslib.as_array's, without importing numpy.ctypeslib: 0.6 ms)
        self.np = np.frombuffer(memoryview(self.buf), dtype=dtype)[: self.n_values]
        start, off = {}, 0
        for vr in vrs:
            start[vr] = off
            off += sizes[vr]
        self.start = start
        self.set, self.get, self.set_name, self.get_name, self.c_set, self.c_get = calls.raw_real(type_)


class BoundIO:
    """Fast input/output access (from :meth:`fmu.loader.FmuPlant.bind`)."""

    def __init__(self, plant, ins, outs):
        self.plant = plant
        self.input_names = [r.name for r in ins]
        self.output_names = [r.name for r in outs]
        calls = plant._calls
        for r in ins:
            if r.offset is None and r.size != 1:
                raise FmuUsageError(f"input '{r.name}': variable '{r.var.name}' has {r.size} elements; "
                                    f"name one element, e.g. '{r.var.name}[1]'")
        self._nu, self._ny = len(ins), len(outs)

        def key(r):
            return (r.type, r.var.variability == "discrete")

        keys = list(dict.fromkeys(key(r) for r in ins))
        self._in = [_Group(calls, t, [r for r in ins if key(r) == (t, d)], d) for t, d in keys]
        # Model Exchange: a discrete input may change only in event mode (FMI 2.0 section 3.2.3,
        # FMI 3.0 section 3.2.3): a change is set between fmiEnterEventMode and the restart of
        # the integrator (plant.set_in_event_mode)
        self._me_discrete = plant.kind == "me" and any(d for _, d in keys)
        for g in self._in:
            # an element of an input array is set by setting the whole array: start from its values
            if g.n_values > g.n_vr or len({r.vr for r in ins}) < len(ins):
                st = g.get(g.vr, g.n_vr, g.buf, g.n_values)
                if st > 1:
                    raise plant._call_error(g.get_name, f"status {status_text(st)}", st)
        self._out = [_Group(calls, t, [r for r in outs if r.type == t]) for t in ("Float64", "Float32")
                     if any(r.type == t for r in outs)]
        # where each input comes from in u, and where each output goes
        self._u_map = [(g, [(i, g.start[r.vr] + (r.offset or 0)) for i, r in enumerate(ins) if key(r) == kk])
                       for g, kk in zip(self._in, keys)]
        self._y_map = []
        for g in self._out:
            idx = [i for i, r in enumerate(outs) if r.type == g.type]
            src = [g.start[outs[i].vr] + (outs[i].offset or 0) for i in idx]
            self._y_map.append((g, np.array(idx), np.array(src)))
        self.simple = (not self._me_discrete and len(self._in) <= 1 and len(self._out) <= 1
                       and all(g.type == "Float64" for g in self._in + self._out)
                       and (not self._out or (self._out[0].n_values == self._ny and self._out[0].n_vr == self._ny))
                       and (not self._in or (self._in[0].n_vr == self._nu and self._in[0].n_values == self._nu)))
        if self.simple:
            self._y_np = self._out[0].np if self._out else np.zeros(0)
        else:
            self._y_np = np.zeros(self._ny)
        self._dostep = plant._raw_dostep
        self._term_flag = getattr(plant._calls, "terminate_flag", None) if plant.kind == "cs" else None
        self._step_name = plant._step_name

    def _fail(self, fname, st):
        p = self.plant
        raise p._call_error(fname, f"status {status_text(st)}", st)

    def set_inputs(self, u) -> None:
        """Set the bound inputs (scalar or sequence, in the order bound) without stepping."""
        if not self._nu:
            return
        if self._nu == 1 and not hasattr(u, "__len__"):
            u = (u,)
        changed = []
        for g, idx in self._u_map:
            for i, k in idx:
                x = u[i]
                if x != x or x in (math.inf, -math.inf):
                    raise FmuUsageError(f"input '{self.input_names[i]}' = {x}: inputs must be finite")
                g.buf[k] = x
            if self._me_discrete and g.discrete:
                vals = tuple(g.np)
                if vals != g.last:
                    changed.append(g)
                    g.last = vals
                continue
            st = g.set(g.vr, g.n_vr, g.buf, g.n_values)
            if st > 1:
                self._fail(g.set_name, st)
        if changed:
            def set_discrete():
                for g in changed:
                    st = g.set(g.vr, g.n_vr, g.buf, g.n_values)
                    if st > 1:
                        self._fail(g.set_name, st)

            self.plant.set_in_event_mode(set_discrete)

    def read(self) -> np.ndarray:
        """Current values of the bound outputs (a preallocated array, overwritten by the next call)."""
        for g, idx, src in self._y_map:
            st = g.get(g.vr, g.n_vr, g.buf, g.n_values)
            if st > 1:
                self._fail(g.get_name, st)
            if not self.simple:
                self._y_np[idx] = g.np[src]
        y = self._y_np
        s = float(np.sum(y)) if self._ny else 0.0
        if s - s != 0.0:
            bad = [n for n, v in zip(self.output_names, y) if not math.isfinite(v)]
            raise self.plant._call_error(self._step_name, f"non-finite values of {', '.join(bad)}")
        return y

    def step(self, h: float, u=None) -> np.ndarray:
        """Set the inputs to ``u`` (scalar or sequence), advance by ``h``, return the outputs."""
        p = self.plant
        if u is not None:
            if self.simple and self._nu == 1:
                x = u[0] if hasattr(u, "__len__") else u
                if x - x != 0.0:
                    raise FmuUsageError(f"input '{self.input_names[0]}' = {x}: inputs must be finite")
                g = self._in[0]
                g.buf[0] = x
                st = g.set(g.vr, 1, g.buf, 1)
                if st > 1:
                    self._fail(g.set_name, st)
            else:
                self.set_inputs(u)
        st = self._dostep(p._time, h)
        tf = self._term_flag
        if st > 1 or (st and p._terminated()) or (tf is not None and tf.value):
            if p._terminated():
                raise p._call_error(self._step_name, p._termination_text())
            self._fail(self._step_name, st)
        p._time += h
        return self.read()

    def input_value_references(self) -> list[int]:
        """The value references of the bound inputs, in the order bound (for a compiled caller
        that sets them itself, see :meth:`native`)."""
        return [vr for g in self._in for vr in g.vr[:g.n_vr]]

    def native(self):
        """Raw handles for a compiled caller (the master's fine loop), or ``None`` when the binding
        is not the simple case (one scalar Float64 input, scalar Float64 outputs).

        Returns ``(major, set_fn, step_fn, get_fn, instance, step_context, u_vr, y_vr, y_buf)``:
        ``set_fn``/``get_fn`` are the FMU's fmi*SetReal/GetReal or fmi3Set/GetFloat64 (called with
        ``instance``), ``step_fn`` is fmi*DoStep (called with ``instance``) or, for Model Exchange,
        the integrator's ``pneumo_me_step`` with the FMI 2 doStep signature (called with
        ``step_context``). A caller that steps this way must advance the plant's time itself
        (:meth:`advance_time`).
        """
        p = self.plant
        if not self.simple or self._nu != 1 or p._native_step is None:
            return None
        gi, go = self._in[0], (self._out[0] if self._out else None)
        step_fn, ctx, style = p._native_step
        return (p.major, gi.c_set, step_fn, go.c_get if go else gi.c_get, p._calls.inst, ctx, style,
                gi.vr, go.vr if go else gi.vr, go.buf if go else gi.buf)

    def advance_time(self, t: float) -> None:
        """Set the plant's time after native stepping (see :meth:`native`)."""
        self.plant._time = t
