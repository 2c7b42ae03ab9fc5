"""The master's controller instants compiled (``cosim/c/period_loop.[ch]``), for the common case.

In Python a controller instant costs ~20 us of interpreter work (encoder, controller call, D/A,
the recorded row, the checks) beside the ~110 us of the fine loop's C per period (100 plant steps). The compiled loop
runs up to :data:`CHUNK` consecutive samples and periods in one call: for each, the encoder, the
controller's compiled step (``pn_adaptive_step`` of controller/c/controller_core.c, called through
a function pointer on the controller's own context), the delay, the D/A, the recorded row (into a
buffer this module owns) and the period (``pn_fine_loop_run`` of cosim/c/fine_loop.c, called on
the fine loop's own struct), in the floating-point order of :meth:`cosim.master.Master._sample`,
which stays the oracle (tests/test_period_loop.py: every recorded column equal, the summary too).

:func:`period_loop_for` decides whether a run can take it: the built-in adaptive controller with
the compiled RLS, the compiled fine loop in its one-call form (no time tables), no profile, the
recorder's batched mode, a delay of at most ``PN_PERIOD_MAXDELAY`` samples. Everything else runs
the Python loop of the master, unchanged (``Master.period_loop = False``: always). The master
runs in Python every sample the compiled loop does not start (a timed event due, a check that
will fault) and raises the faults it reports.
"""
from __future__ import annotations

import math
from collections import deque
from pathlib import Path

import numpy as np

from common import native

FOLDER = Path(__file__).resolve().parent / "c"
HEADER = FOLDER / "period_loop.h"
SOURCES = (FOLDER / "period_loop.c", FOLDER / "fine_loop.h")

#: samples per call: the progress bar and Ctrl-C (handled between calls) stay responsive
CHUNK = 91

#: why :meth:`PeriodLoop.run` returned: the ``PN_PERIOD_*`` of the header (checked at load)
PN_PERIOD_DONE, PN_PERIOD_AT_CHECK, PN_PERIOD_NONFINITE_U, PN_PERIOD_PLANT = 0, 1, 2, 3


def load_library():
    """``(ffi, lib)`` of the period loop (built once, cached by source hash).

    Raises
    ------
    common.ccache.CBuildError
        No prebuilt library fits and no C compiler can build one (the message says what to install).
    """
    ffi, lib = native.load("period_loop", HEADER, SOURCES, what="the master's period loop")
    codes = (lib.PN_PERIOD_DONE, lib.PN_PERIOD_AT_CHECK, lib.PN_PERIOD_NONFINITE_U, lib.PN_PERIOD_PLANT)
    if codes != (PN_PERIOD_DONE, PN_PERIOD_AT_CHECK, PN_PERIOD_NONFINITE_U, PN_PERIOD_PLANT):
        raise RuntimeError(f"cosim/c/period_loop.h's stop codes {codes} differ from cosim/period_loop.py's")
    return ffi, lib


class PeriodLoop:
    """The compiled samples of one run, bound to its controller, fine loop, recorder and settings.

    ``lp``: the master's loop settings (:class:`cosim.master._Loop`); ``out_indices``: ``(i_pa,
    i_pb, i_dp)``, ``None`` for an output the plant does not map.
    """

    def __init__(self, ctrl, stepper, rec, lp, Ts: float, n_ctrl: int, valve_input: bool, out_indices,
                 ncols: int):
        ffi, lib = load_library()
        blk = stepper.blk
        self._ffi, self._run = ffi, lib.pn_period_loop_run
        self.ctrl, self.stepper, self.blk, self.rec, self.lp = ctrl, stepper, blk, rec, lp
        c = self._c = ffi.new("pn_period_loop *")
        fine_fn, fine = blk.native()
        c.fine_fn, c.fine = ffi.cast("void *", fine_fn), ffi.cast("void *", fine)
        a = ctrl.native()
        n = ctrl.config.n
        m = 2 * n
        c.ctrl_fn, c.ctrl = ffi.cast("void *", a["step"]), ffi.cast("void *", a["ctx"])
        c.theta, c.P = ffi.cast("double *", a["theta"]), ffi.cast("double *", a["P"])
        c.l, c.p = ffi.cast("double *", a["l"]), ffi.cast("double *", a["p"])
        c.nl, c.np = ffi.cast("int *", a["nl"]), ffi.cast("int *", a["np"])
        c.n = n
        c.switch_time = ctrl.config.switch_time
        c.Ts = Ts   # t_j = j Ts, as the master computes it
        enc, dac = lp.enc, lp.dac
        c.beta_scale, c.q, c.enc_round = lp.beta_scale, enc.resolution_rad, enc.mode == "round"
        self._noise = lp.noise   # kept alive: C reads it
        c.noise = ffi.from_buffer("double[]", lp.noise) if lp.noise is not None else ffi.NULL
        self._yref = lp.yref
        c.yref = ffi.from_buffer("double[]", lp.yref)
        c.dac_vmin, c.dac_step, c.dac_top = dac.v_min, dac.step, float(dac.n_levels - 1)
        self.delay = lp.delay
        c.delay_n = lp.delay.n_samples if lp.delay is not None else 0
        c.valve_input = valve_input
        c.lo, c.hi, c.p_min, c.p_max, c.limit = lp.lo, lp.hi, lp.p_min, lp.p_max, lp.limit
        i_pa, i_pb, i_dp = out_indices
        c.i_pa, c.i_pb, c.i_dp = (-1 if i is None else i for i in (i_pa, i_pb, i_dp))
        c.n_fine = stepper.N
        c.n_ctrl = n_ctrl
        c.decimation = lp.decimation
        c.ncols = ncols
        self._rows = np.full((lib.PN_PERIOD_MAXROWS, ncols), math.nan)
        self._aux = np.zeros((lib.PN_PERIOD_MAXROWS, 2 + m))
        c.rows = ffi.from_buffer("double[]", self._rows)
        c.aux = ffi.from_buffer("double[]", self._aux)
        c.at_bound, c.trace_limit = rec._at_bound, rec.trace_limit

    def run(self, j: int, j_end: int) -> tuple[int, int]:
        """Samples ``j .. j_end - 1``; ``(where it stopped, PN_PERIOD_* code)``. The controller's
        status, the recorder's rows, the delay's line, the plant's time and the valve voltage are
        brought up to date before it returns."""
        c, lp, ctrl, blk = self._c, self.lp, self.ctrl, self.blk
        blk.set_gain(lp.kp or 0.0)
        c.G = lp.G if lp.G is not None else 0.0
        c.n_events = float(lp.n_events)
        c.estimating = bool(ctrl.estimating)
        c.adapting = ctrl.adapting
        delay = self.delay
        if delay is not None:
            c.delay_buf[0:delay.n_samples] = list(delay._buf)
            c.delay_head = 0
        c.j = j
        stop = self._run(c, j_end)
        ctrl.set_adapting(c.adapting)
        if delay is not None:
            h, k = c.delay_head, delay.n_samples
            line = self._ffi.unpack(c.delay_buf, k)
            delay._buf = deque(line[h:] + line[:h])
        blk.sync_time()
        self.stepper.v = blk.last_v
        if c.n_rows:
            self.rec.add_block(self._rows[:c.n_rows], self._aux[:c.n_rows])
        return c.j, stop

    @property
    def u(self) -> float:
        """The controller output of a ``PN_PERIOD_NONFINITE_U`` stop."""
        return self._c.u

    def raise_plant_error(self) -> None:
        """The fine loop's failure of a ``PN_PERIOD_PLANT`` stop, as :meth:`NativeBlock.run_period`
        raises it."""
        self.blk.raise_status(self._c.fine_status, self.stepper.N)


def period_loop_for(master, lp, stepper, rec, prof, n_ctrl: int) -> PeriodLoop | None:
    """The :class:`PeriodLoop` of a run when everything on its path is supported, else ``None``
    (the master's Python loop runs).

    Raises
    ------
    common.ccache.CBuildError
        The run could take it but the loop cannot be built (no prebuilt copy, no C compiler).
    """
    from controller import AdaptivePolePlacement

    ctrl = master.controller
    if prof is not None:
        return None
    if not isinstance(ctrl, AdaptivePolePlacement) or ctrl.native() is None or stepper.blk is None:
        return None
    if not stepper._one_call or rec._parts is None or rec.batch == 1 or rec._at_bound is None:
        return None
    names = rec.recorder.names
    n = ctrl.config.n
    # the row the C loop writes is the one RunRecorder._record_parts builds: check the layout
    layout = {"theta_a1": 11, "l0": 11 + 2 * n, "p0": 11 + 3 * n, "P_trace": 11 + 4 * n,
              "id_design_radius": 11 + 4 * n + 5}
    if rec.ncoef != n or any(names.index(k) != i for k, i in layout.items()) or len(names) != 19 + 4 * n:
        return None
    _, lib = load_library()
    if lp.delay is not None and lp.delay.n_samples > lib.PN_PERIOD_MAXDELAY:
        return None
    return PeriodLoop(ctrl, stepper, rec, lp, master.sc.Ts, n_ctrl, master.valve_input,
                      (master.i_pa, master.i_pb, lp.i_dp), len(names))
