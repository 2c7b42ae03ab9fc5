"""What a run records at a controller instant: the columns of ``results.csv`` and their rows."""
from __future__ import annotations

import math

from controller.health import at_bound, closed_loop_radius, trace_limit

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


class RunRecorder:
    """Fills a :class:`~cosim.recorder.Recorder` (:attr:`recorder`) with one row per recorded
    controller instant; what the controller exposes (estimates, compensator, covariance) is
    resolved once here, not at every sample. The recorder alone goes into the run's result."""

    def __init__(self, controller_spec, ctrl, capacity: int, recorder_class: type[Recorder] = Recorder):
        cols, n = run_columns(controller_spec)
        self.recorder = recorder_class(cols, capacity)
        self.ctrl = ctrl
        self.adaptive = n > 0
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

    def record(self, t, y_ref, counts, beta, u, u_dac, dp_d, dp, pa, pb, v, n_events) -> None:
        ctrl, coef, ncoef = self.ctrl, self.coef, self.ncoef
        row = [t, y_ref, counts, beta, u, u_dac, dp_d, dp, pa, pb, v]
        if self.adaptive:
            row += list(ctrl.theta)
        lc = list(coef.l)[:ncoef] if coef is not None else []
        pc = list(coef.p)[:ncoef] if coef is not None else []
        row += lc + [math.nan] * (ncoef - len(lc)) + pc + [math.nan] * (ncoef - len(pc))
        row += [ctrl.P_trace if self.has_trace else (self.est.trace if self.est is not None else math.nan),
                float(ctrl.status.get("adapting", False)),
                float(n_events)]
        if self.adaptive:
            r = closed_loop_radius(ctrl.theta, lc, pc) if self.design else math.nan
            designed = bool(ctrl.status.get("adapting", False))
            th = ctrl.theta
            row += [float(at_bound(self.est)) if self.est is not None else math.nan, self.trace_limit,
                    r, (float(r >= 1.0) if designed else 0.0) if r == r else math.nan,
                    closed_loop_radius(th, *self.lead) if self.lead is not None else math.nan]
        self.recorder.add(row)
