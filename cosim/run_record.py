"""What a run records at a controller instant: the columns of ``results.csv`` and their rows."""
from __future__ import annotations

import math

import numpy as np

from controller.health import at_bound, closed_loop_radii, closed_loop_radii_few, trace_limit

from .recorder import Recorder


def run_columns(controller) -> tuple[list[tuple[str, str, str]], int]:
    """``([(name, unit, description)], n)`` for a ``[controller]`` spec; ``n``: the estimated
    model's order (0 for the lead compensator alone)."""
    n = controller.order if controller.kind != "lead" else 0
    cols = [("t_s", "s", "time"), ("ref_counts", "counts", "desired position y_d"),
            ("beta_counts", "counts", "encoder reading (truncated)"), ("beta_rad", "rad", "arm angle"),
            ("u_ctrl_V", "V", "controller output before the D/A"), ("u_dac_V", "V", "D/A output held (ZOH)"),
            ("dp_cmd_Pa", "Pa", "pressure-difference command dp_d"), ("dp_Pa", "Pa", "pressure difference"),
            ("p_a_Pa", "Pa", "pressure in chamber A"), ("p_b_Pa", "Pa", "pressure in chamber B"),
            ("v_valve_V", "V", "valve voltage from the analog loop (last fine step)")]
    cols += [(f"theta_a{i+1}", "1", f"estimate a{i+1}") for i in range(n)]
    cols += [(f"theta_b{i+1}", "counts/V", f"estimate b{i+1}") for i in range(n)]
    cols += [(f"l{i}", "1", f"compensator L coefficient {i}") for i in range(max(n, 2))]
    cols += [(f"p{i}", "V/count", f"compensator P coefficient {i}") for i in range(max(n, 2))]
    cols += [("P_trace", "1", "trace of the RLS covariance"), ("adapting", "1", "1 after the switch time"),
             ("events", "1", "timed events applied so far")]
    if n:
        cols += HEALTH_COLUMNS
    return cols, n


#: The estimator's health per recorded instant (controller/health.py; summary.json's
#: ``identification``).
HEALTH_COLUMNS = [
    ("id_at_bound", "1", "1 when the estimate is at (or within 2 % of) a bound of its search range"),
    ("id_trace_limit", "1", "trace of the estimator's prior covariance: above it the covariance diverged"),
    ("id_design_radius", "1", "largest |z| of A L + B P: the compensator in use (the lead before the "
                              "switch) closed around the estimated model (frozen time; nan for MRAC)"),
    ("id_unstable_design", "1", "1 when the pole-placement design is unstable around the model it was "
                                "designed from (radius >= 1 after the switch)"),
    ("id_lead_radius", "1", "largest |z| of A L + B P for the fixed lead (which stabilises the plant) "
                            "closed around the estimated model: >= 1 contradicts the data"),
]


def _bits(x) -> np.ndarray:
    """The float64 values ``x`` as their bit patterns (equal only when identical, -0.0 != 0.0)."""
    return np.ascontiguousarray(x, dtype=np.float64).view(np.uint64)


def _floats(x) -> list:
    # tolist: Python floats, which the recorder's row assignment converts faster than numpy scalars
    return x.tolist() if hasattr(x, "tolist") else list(x)


class RunRecorder:
    """Fills a :class:`~cosim.recorder.Recorder` (:attr:`recorder`) with one row per recorded
    controller instant; what the controller exposes (estimates, compensator, covariance) is
    resolved once here, not at every sample. The recorder alone goes into the run's result.

    The frozen-time radii (``id_design_radius``, ``id_unstable_design``, ``id_lead_radius``) are
    functions of the row's estimate and compensator: they are filled in batches of
    :attr:`BATCH` rows (:func:`~controller.health.closed_loop_radii`, one LAPACK call for all)
    and by :meth:`finish` at the end of the run; nothing in the run reads them while it runs.
    A row shows ``nan`` there until its batch is filled. A :attr:`~cosim.recorder.Recorder.durable`
    recorder (the isolation's child, which a crashing FMU may kill before :meth:`finish`) gets
    them at every row.
    """

    #: rows per batch of radii: 2048 rows (a 20 s run's) cost ~0.3 ms of CPU per simulated second
    #: less than batches of 128 (paper-fig7, 1821 rows); the radii of a row do not depend on the batch
    BATCH = 2048

    def __init__(self, controller_spec, ctrl, capacity: int, recorder_class: type[Recorder] = Recorder):
        cols, n = run_columns(controller_spec)
        self.recorder = recorder_class(cols, capacity)
        self.ctrl = ctrl
        self.adaptive = n > 0
        self.n = n
        self.ncoef = max(n, 2)
        self.coef = ctrl if hasattr(ctrl, "l") else getattr(ctrl, "lead", None)
        self.has_trace = hasattr(ctrl, "P_trace")
        est = getattr(ctrl, "rls", None)
        self.est = est if self.adaptive else None
        self.trace_limit = trace_limit(est) if self.est is not None else math.nan
        # the frozen-time loop A L + B P is the pole-placement controller's (MRAC's R, S, T differ)
        self.design = self.adaptive and hasattr(ctrl, "a_star")
        lead = getattr(ctrl, "lead", None)
        self.lead = (list(lead.l), list(lead.p)) if self.adaptive and lead is not None and hasattr(lead, "l") else None
        names = self.recorder.names
        if self.adaptive:
            self._i_theta, self._i_l, self._i_p = names.index("theta_a1"), names.index("l0"), names.index("p0")
            self._i_adapting, self._i_radius = names.index("adapting"), names.index("id_design_radius")
        # the adaptive pole placement hands its part of the row over as floats in one call
        self._parts = getattr(ctrl, "recorded", None) if self.adaptive and self.coef is ctrl and self.has_trace else None
        # an estimator whose at_bound is a class constant (RLS, BCLS, IV: False) is read once
        const = isinstance(getattr(type(est), "at_bound", None), bool) if est is not None else False
        self._at_bound = float(at_bound(est)) if const else None
        self._pads = [[math.nan] * k for k in range(self.ncoef + 1)]
        self.batch = 1 if self.recorder.durable else self.BATCH
        self._first_pending = 0           # first row whose radii are not filled yet
        self._lengths: list[tuple[int, int]] = []   # (len L, len P) in use at each pending row
        # _record_parts: the terms of trace(P) of each pending row (P_trace is filled with the radii)
        self._trace_terms: list[list[float]] = []
        self._rows: list[list[float]] = []   # _record_parts: the rows not added to the recorder yet
        self._i_trace = names.index("P_trace")

    def record(self, t, y_ref, counts, beta, u, u_dac, dp_d, dp, pa, pb, v, n_events) -> None:
        if self._parts is not None and self.batch != 1:
            self._record_parts(t, y_ref, counts, beta, u, u_dac, dp_d, dp, pa, pb, v, n_events)
            return
        ctrl, coef, ncoef = self.ctrl, self.coef, self.ncoef
        row = [t, y_ref, counts, beta, u, u_dac, dp_d, dp, pa, pb, v]
        if self.adaptive:
            row += _floats(ctrl.theta)
        lc = _floats(coef.l)[:ncoef] if coef is not None else []
        pc = _floats(coef.p)[:ncoef] if coef is not None else []
        nl, np_ = len(lc), len(pc)
        row += lc + [math.nan] * (ncoef - nl) + pc + [math.nan] * (ncoef - np_)
        row += [ctrl.P_trace if self.has_trace else (self.est.trace if self.est is not None else math.nan),
                float(ctrl.status.get("adapting", False)),
                float(n_events)]
        if self.adaptive:
            row += [float(at_bound(self.est)) if self.est is not None else math.nan, self.trace_limit]
            if self.batch == 1:   # a durable recorder: a row is complete once it is added
                row += self._radii_now(row, lc, pc)
                self.recorder.add(row)
                self._first_pending += 1
                return
            row += [math.nan] * 3   # until the batch is filled (_fill)
        self.recorder.add(row)
        if self.adaptive:
            self._lengths.append((nl, np_))
            if len(self._lengths) >= self.batch:
                self._fill()

    def _record_parts(self, t, y_ref, counts, beta, u, u_dac, dp_d, dp, pa, pb, v, n_events) -> None:
        """:meth:`record` of a controller with ``recorded()`` (the same row, built from one call)."""
        parts = self._parts
        assert parts is not None  # record() calls this only when the controller has recorded()
        theta, lc, pc, trace_terms, adapting = parts()
        ncoef, pads = self.ncoef, self._pads
        if len(lc) > ncoef:
            lc = lc[:ncoef]
        if len(pc) > ncoef:
            pc = pc[:ncoef]
        nl, np_ = len(lc), len(pc)
        ab = self._at_bound
        # the rows wait in _rows until their batch is filled (_fill), then go in at once
        self._rows.append([t, y_ref, counts, beta, u, u_dac, dp_d, dp, pa, pb, v, *theta, *lc, *pads[ncoef - nl],
                           *pc, *pads[ncoef - np_], math.nan, adapting, float(n_events),
                           float(at_bound(self.est)) if ab is None else ab, self.trace_limit,
                           math.nan, math.nan, math.nan])
        self._lengths.append((nl, np_))
        self._trace_terms.append(trace_terms)
        if len(self._lengths) >= self.batch:
            self._fill()

    def add_block(self, rows: np.ndarray, aux: np.ndarray) -> None:
        """Rows recorded by the compiled period loop (:mod:`cosim.period_loop`): ``rows`` as
        :meth:`_record_parts` builds them (``nan`` in ``P_trace`` and the radii), ``aux`` their
        ``[len L, len P, trace terms...]``, one row each."""
        if self._rows:   # rows of samples the Python loop ran go in first
            self.recorder.add_rows(self._rows)
            self._rows.clear()
        rec, n = self.recorder, len(rows)
        if rec.n + n <= len(rec.data):
            rec.data[rec.n:rec.n + n] = rows
            rec.n += n
        else:
            rec.add_rows(list(rows))
        self._lengths += map(tuple, aux[:, :2].astype(int).tolist())
        self._trace_terms += aux[:, 2:].tolist()
        if len(self._lengths) >= self.batch:
            self._fill()

    def finish(self, radii: bool = True) -> None:
        """Fill the radii of the rows recorded since the last batch (the run's end, or a fault).

        ``radii=False``: the rows and ``P_trace`` now, the radii left to the recorder's
        :meth:`~cosim.recorder.Recorder.complete` (6-10 ms of CPU for paper-fig7's 1821 rows,
        which ``pneumo run`` does after handing the figures' columns to its plot process:
        no figure shows the radii)."""
        if not (self.adaptive and self._lengths):
            return
        if radii:
            self._fill()
        else:
            self._flush()
            self.recorder.defer(self._fill_radii)

    def _fill(self) -> None:
        """The radii of the pending rows, written into the recorder."""
        self._flush()
        self._fill_radii()

    def _flush(self) -> None:
        """The pending rows into the recorder, with their ``P_trace``."""
        if self._rows:
            self.recorder.add_rows(self._rows)
            self._rows.clear()
        if self._trace_terms:
            self._fill_traces(self.recorder.data, self._first_pending)

    def _fill_radii(self) -> None:
        """The radii of the pending rows (in the recorder already: :meth:`_flush`)."""
        data = self.recorder.data
        i0 = self._first_pending
        i1 = i0 + len(self._lengths)
        k = self._i_radius
        data[i0:i1, k:k + 3] = self._radii(np.asarray(data[i0:i1], dtype=float), self._lengths)
        self._first_pending = i1
        self._lengths.clear()

    def _fill_traces(self, data, i0: int) -> None:
        """``P_trace`` of the pending rows from their terms: ``np.add.reduce`` along the rows of
        equal length sums each row as ``ndarray.trace`` sums the diagonal (the same numbers)."""
        terms = self._trace_terms
        k = self._i_trace
        n = {len(x) for x in terms}
        if len(n) == 1:
            data[i0:i0 + len(terms), k] = np.add.reduce(np.array(terms, dtype=float), axis=1)
        else:
            for i, x in enumerate(terms):
                data[i0 + i, k] = np.add.reduce(np.array(x, dtype=float))
        terms.clear()

    def _radii_now(self, row: list, lc: list, pc: list) -> list[float]:
        """The three radius columns of one row being recorded (what :meth:`_radii` gives it)."""
        theta = row[self._i_theta:self._i_theta + 2 * self.n]
        pairs = ([(theta, lc, pc)] if self.design else []) + ([(theta, *self.lead)] if self.lead is not None else [])
        r = closed_loop_radii_few(pairs)
        rd = r[0] if self.design else math.nan
        rl = r[-1] if self.lead is not None else math.nan
        unstable = (float(rd >= 1.0) if row[self._i_adapting] != 0.0 else 0.0) if rd == rd else math.nan
        return [rd, unstable, rl]

    def _radii(self, rows: np.ndarray, lengths: list[tuple[int, int]]) -> np.ndarray:
        """``(N, 3)``: design radius, unstable design, lead radius of recorded ``rows`` (their
        estimate and compensator, ``lengths``: the lengths of L and P in use at each). The design's
        and the lead's polynomials of equal lengths go into one batch."""
        theta = rows[:, self._i_theta:self._i_theta + 2 * self.n]
        out = np.full((len(rows), 2), math.nan)   # design radius, lead radius
        jobs: dict[tuple[int, int], list] = {}  # (len L, len P) -> [(column of out, rows, L, P)]
        as_lead = np.zeros(0, dtype=int)   # rows whose compensator is the lead: design radius = lead radius
        if self.design:
            lens = np.asarray(lengths)
            # rows with the lead and rows with the design have L, P of different lengths
            for nl, np_ in {tuple(x) for x in lens.tolist()}:
                g = np.flatnonzero((lens[:, 0] == nl) & (lens[:, 1] == np_))
                L, P = rows[g, self._i_l:self._i_l + nl], rows[g, self._i_p:self._i_p + np_]
                if self.lead is not None and (nl, np_) == (len(self.lead[0]), len(self.lead[1])):
                    # the lead's L and P bit for bit (the lead's polynomial on that row's estimate):
                    # the lead's radius, computed once
                    same = (_bits(L) == _bits(self.lead[0])).all(axis=1) & (_bits(P) == _bits(self.lead[1])).all(axis=1)
                    as_lead, g, L, P = g[same], g[~same], L[~same], P[~same]
                if g.size:
                    jobs.setdefault((nl, np_), []).append((0, g, L, P))
        if self.lead is not None:
            ll, pl = self.lead
            g = np.arange(len(rows))
            jobs.setdefault((len(ll), len(pl)), []).append((1, g, np.tile(ll, (g.size, 1)), np.tile(pl, (g.size, 1))))
        for parts in jobs.values():
            if len(parts) == 1:
                _, g, L, P = parts[0]
                r = closed_loop_radii(theta[g], L, P)
            else:
                r = closed_loop_radii(np.concatenate([theta[g] for _, g, _, _ in parts]),
                                      np.concatenate([L for _, _, L, _ in parts]),
                                      np.concatenate([P for _, _, _, P in parts]))
            i = 0
            for col, g, _, _ in parts:
                out[g, col] = r[i:i + g.size]
                i += g.size
        out[as_lead, 0] = out[as_lead, 1]
        r = out[:, 0]
        designed = rows[:, self._i_adapting] != 0.0
        with np.errstate(invalid="ignore"):
            unstable = np.where(np.isnan(r), math.nan, np.where(designed, (r >= 1.0).astype(float), 0.0))
        return np.column_stack([r, unstable, out[:, 1]])
