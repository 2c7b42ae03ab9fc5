"""Metrics of a run for ``summary.json``.

* ``rms_error_before_counts`` / ``rms_error_after_counts``: RMS of ``beta - y_d`` before and after
  the controller's switch time (lead vs. adaptive), skipping the first second of start-up;
* ``steady_offset_counts``: mean of ``beta - y_d`` over the last quarter of the run (for a sine
  reference this is the gravity offset of the paper's Fig. 6-7);
* ``tracking_ratio_after_before``: the ratio of the two; above ~2 the adaptive loop is worse than
  the lead (the paper's order-3 and MRAC experiences) even when it stays bounded;
* ``peak_dp_Pa``: largest ``|p_a - p_b|``;
* ``verdict``: ``tracks``, ``degraded``, ``unstable`` or ``fault``, from the criteria below, all in
  ``criteria`` with the thresholds they were compared with (:data:`VERDICT_THRESHOLDS`);
* ``stable``: kept for sweep tables: true iff the verdict is ``tracks`` or ``degraded``.

Verdict criteria (``e = beta - y_d`` in counts; "before" = from ``min(1 s, switch/2)`` to the
switch, where the fixed lead compensator runs; "after" = from the switch on; a lead-only run is
judged on its whole run after start-up against no reference controller):

* ``envelope_growth`` = ``max|e|`` over the last quarter of the run / that of the third quarter.
  A loop whose error grows is unstable: growth beyond ``1.5 x + 5 counts`` -> ``unstable``.
* ``saturation_fraction``: fraction of the samples after the switch at which the controller output
  sits at its limit (``|u| >= 0.99 u_limit``). A loop held at the actuator limits for more than a
  quarter of the time is a saturated limit cycle, not a working linear loop -> ``unstable``; more
  than 2 % -> ``degraded``.
* ``tracking_ratio`` = RMS error after / RMS error before the switch, i.e. against the lead's in
  the same run: above 1.25 (the adaptive loop tracks more than 25 % worse than the lead it
  replaces) -> ``degraded``.
* ``excursion_ratio`` = ``max|e|`` after / ``max|e|`` before the switch: above 2 (excursions twice
  the lead's worst, e.g. the +-280 counts of an order-3 model against +-51) -> ``degraded``.

``fault`` (the run ended early: FMU error, pressure or stroke limits) overrides everything;
``unstable`` is checked before ``degraded``; otherwise ``tracks``. The thresholds are not tuned to
any one scenario: measured values of the paper scenarios sit well away from them (README).
``criteria["judged_against"]`` says what the run was compared with (a lead-only run: envelope and
saturation only).

``identification`` is the second part of the verdict, about the estimate, not the tracking
(:data:`IDENTIFICATION_THRESHOLDS`; per-sample columns ``id_*`` of ``results.csv``, from
:mod:`controller.health`), over the samples from ``min(1 s, switch/2)`` on:

* ``diverged``: ``trace P`` above the trace of the estimator's prior covariance (``2n P0`` for
  RLS, BCLS, IV; ``2 P0`` for the structured ones) or not finite;
* ``unstable-design``: after the switch, the frozen-time closed loop ``A L + B P`` (the
  pole-placement compensator in use against the model it was designed from) has a root on or
  outside the unit circle more than 1 % of the time. By construction it is ``A*`` whenever eq. 20
  was solved, so this catches the fallbacks (the last good compensator kept against a new
  estimate). Not judged, but in ``criteria["lead_unstable_on_estimate_fraction"]``: the share of
  the samples before the switch at which the running lead would not stabilise the estimated model
  (the real loop is stable then, so such an estimate contradicts the data). Judged, from the switch
  on: the fixed lead (which stabilised the plant in the lead phase) closed around the estimate is
  unstable more than 5 % of the time (``lead_unstable_on_estimate_after_switch_fraction``, column
  ``id_lead_radius``): the estimate contradicts the data (the paper's order-3 RLS);
* ``at-bound``: the estimate is at (within 2 % of) a bound of the estimator's search range more
  than 5 % of the time, or at the last sample;
* ``consistent``: none of these (the checks found nothing; not a proof the model is right);
* ``not-estimated``: no estimator in the loop (lead only).

The first that applies, in this order, is the verdict; ``reasons`` lists all that apply.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, TypedDict, cast

import numpy as np

if TYPE_CHECKING:
    from .result import Profile, RunResult


class LatticeSummary(TypedDict, total=False):
    """The lattice's J_N (eq. 15) as ``summary.json`` holds it (keys: the order N as text)."""

    lattice_J: dict[str, float]
    lattice_theta: dict[str, list[float]]
    lattice_equations: int


class OfflineSummary(LatticeSummary, total=False):
    """``summary.json["offline"]``: :class:`cosim.result.Offline` as plain JSON."""

    identify: dict[str, Any]
    lattice_step: int
    lattice_window: Any
    error: str


class VariantSummary(LatticeSummary, total=False):
    """A ``compare_nominal`` variant's numbers (``summary.json["variants"][beta]``)."""

    status: str
    rms_error_before_counts: float | None
    verdict: str
    stable: bool


class Summary(TypedDict, total=False):
    """The content of ``summary.json`` (module docstring; NaN and infinities are ``None``):
    errors in counts, pressures in Pa, times in s."""

    scenario: str
    description: str
    status: str
    message: str
    fault_time_s: float | None
    simulated_s: float
    samples: int
    rms_error_before_counts: float | None
    rms_error_after_counts: float | None
    tracking_ratio_after_before: float | None
    steady_offset_counts: float | None
    peak_dp_Pa: float | None
    final_theta: dict[str, list[float]]
    identification: dict[str, Any]
    verdict: str
    criteria: dict[str, Any]
    stable: bool
    error_envelope_counts: dict[str, float | None]
    controller_status: dict[str, Any]
    design: dict[str, Any]
    plant: dict[str, Any]
    events: list[dict[str, Any]]
    event_recovery: dict[str, Any]
    wall_time_s: float
    real_time_factor: float | None
    warnings: list[str]
    offline: OfflineSummary
    settings: dict[str, Any]
    columns: dict[str, str]
    # added by the writers: the figures written, a profiled run's timing, the comparison runs
    plots: list[str]
    profile: Profile
    variants: dict[str, VariantSummary]
    lead_variant: dict[str, Any]


def _rms(x):
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan


#: Thresholds of the verdict (module docstring).
VERDICT_THRESHOLDS = {
    "envelope_growth_factor": 1.5,      # unstable if env4 > factor * env3 + margin
    "envelope_growth_margin_counts": 5.0,
    "saturation_unstable": 0.25,        # fraction of samples after the switch at |u| = u_limit
    "saturation_degraded": 0.02,
    "tracking_ratio_degraded": 1.25,
    "excursion_ratio_degraded": 2.0,
}


def verdict(status: str, t, e, u, switch_time: float, u_limit: float) -> tuple[str, dict]:
    """``(verdict, criteria)`` of a run (module docstring); ``e`` [counts], ``u`` [V] per sample."""
    th = VERDICT_THRESHOLDS
    t, e, u = (np.asarray(x, float) for x in (t, e, u))
    n = t.size
    lead_only = not math.isfinite(switch_time)
    start = min(1.0, 0.5 * switch_time)
    before = (t >= start) & (t < switch_time)
    after = (t >= switch_time) if not lead_only else (t >= start)

    def amax(x):
        x = np.abs(x[np.isfinite(x)])
        return float(x.max()) if x.size else math.nan

    env3 = amax(e[n // 2: 3 * n // 4]) if n >= 8 else math.nan
    env4 = amax(e[3 * n // 4:]) if n >= 8 else math.nan
    growth = env4 / env3 if env3 > 0 else math.nan
    grows = math.isfinite(env3) and env4 > th["envelope_growth_factor"] * env3 \
        + th["envelope_growth_margin_counts"]
    sat = float(np.mean(np.abs(u[after]) >= 0.99 * u_limit)) if after.any() else math.nan
    track = _rms(e[after]) / _rms(e[before]) if (before.any() and after.any() and not lead_only) \
        else math.nan
    exc = amax(e[after]) / amax(e[before]) if (before.any() and after.any() and not lead_only) \
        else math.nan
    crit = {
        "judged_against": ("envelope and saturation only (lead-only run)" if lead_only else
                           "the fixed lead before the switch in the same run, envelope and saturation"),
        "envelope_growth": growth,
        "envelope_counts": {"third_quarter": env3, "last_quarter": env4},
        "saturation_fraction": sat,
        "tracking_ratio": track,
        "excursion_ratio": exc,
        "max_abs_error_before_counts": amax(e[before]) if not lead_only else math.nan,
        "max_abs_error_after_counts": amax(e[after]),
        "thresholds": dict(th),
        "reasons": [],
    }
    why = crit["reasons"]
    if status != "ok":
        why.append(f"run ended early ({status})")
        return "fault", crit
    if grows:
        why.append(f"error envelope grows {growth:.2f}x (last vs third quarter)")
    if sat > th["saturation_unstable"]:
        why.append(f"controller output at its limit {100 * sat:.0f} % of the time")
    if why:
        return "unstable", crit
    if track > th["tracking_ratio_degraded"]:
        why.append(f"RMS error {track:.2f}x the lead's")
    if exc > th["excursion_ratio_degraded"]:
        why.append(f"excursions {exc:.2f}x the lead's")
    if sat > th["saturation_degraded"]:
        why.append(f"controller output at its limit {100 * sat:.1f} % of the time")
    return ("degraded" if why else "tracks"), crit


#: Thresholds of the identification verdict (module docstring).
IDENTIFICATION_THRESHOLDS = {
    "at_bound_fraction": 0.05,          # at-bound if at a bound more often than this, or at the end
    "unstable_design_fraction": 0.01,   # unstable-design if the frozen-time loop is unstable more often
    "lead_unstable_fraction": 0.05,     # ... or the lead around the estimate, after the switch
    "start_s": 1.0,                     # samples before min(start_s, switch/2) are start-up
}


def identification(t, at_bound, trace, trace_limit, unstable, switch_time: float, radius=None,
                   lead_radius=None) -> dict:
    """The estimator's health over the run (module docstring): ``{"verdict", "criteria", "reasons"}``.

    ``at_bound``, ``unstable`` are the 0/1 columns ``id_at_bound``, ``id_unstable_design``,
    ``trace`` and ``trace_limit`` the columns ``P_trace`` and ``id_trace_limit``, ``radius`` the
    column ``id_design_radius`` (for the lead-phase figure, not judged), ``lead_radius`` the
    column ``id_lead_radius`` (the fixed lead against the estimate).
    """
    th = IDENTIFICATION_THRESHOLDS
    t, ab, tr, lim, un = (np.asarray(x, float) for x in (t, at_bound, trace, trace_limit, unstable))
    rad = np.full_like(t, np.nan) if radius is None else np.asarray(radius, float)
    lrad = np.full_like(t, np.nan) if lead_radius is None else np.asarray(lead_radius, float)
    start = min(th["start_s"], 0.5 * switch_time) if math.isfinite(switch_time) else th["start_s"]
    w = t >= start
    if not w.any():
        w = np.ones_like(t, dtype=bool)

    def frac(x):
        x = x[w]
        x = x[np.isfinite(x)]
        return float(np.mean(x > 0.5)) if x.size else math.nan

    trw = tr[w]
    # a trace never recorded (all nan) is not judged; one that turns non-finite has diverged
    finite = bool(np.all(np.isfinite(trw))) if np.isfinite(trw).any() else True
    tmax = float(np.max(trw[np.isfinite(trw)])) if np.isfinite(trw).any() else math.nan
    limit = float(np.nanmax(lim)) if np.isfinite(lim).any() else math.nan
    abf, unf = frac(ab), frac(un)
    before = np.where(np.isfinite(lrad), lrad, rad)   # before the switch the lead is the design
    lead = w & (t < switch_time) & np.isfinite(before)
    lead_frac = float(np.mean(before[lead] >= 1.0)) if lead.any() else math.nan
    # the lead stabilises the plant (it runs until the switch): an estimate it would not stabilise
    # contradicts the data; judged from the switch on, once the estimator has learnt in the lead phase
    judged = w & (t >= switch_time) & np.isfinite(lrad)
    lead_after = float(np.mean(lrad[judged] >= 1.0)) if judged.any() else math.nan
    end_at_bound = bool(ab[-1] > 0.5) if ab.size and math.isfinite(ab[-1]) else False
    crit = {
        "at_bound_fraction": abf,
        "at_bound_at_end": end_at_bound,
        "trace_P_max": tmax,
        "trace_P_limit": limit,
        "trace_P_final": float(tr[-1]) if tr.size else math.nan,
        "unstable_design_fraction": unf,
        "unstable_design_after_switch_samples": int(np.sum(un[w] > 0.5)),
        "lead_unstable_on_estimate_fraction": lead_frac,
        "lead_unstable_on_estimate_after_switch_fraction": lead_after,
        "from_s": float(start),
        "thresholds": {"at_bound_fraction": th["at_bound_fraction"],
                       "unstable_design_fraction": th["unstable_design_fraction"],
                       "lead_unstable_fraction": th["lead_unstable_fraction"],
                       "trace_P": "trace_P_limit (the estimator's prior trace)"},
    }
    why = []
    verdict_ = "consistent"
    if not finite or (math.isfinite(tmax) and math.isfinite(limit) and tmax > limit):
        why.append(f"covariance diverged: trace P up to {tmax:.3g} > its prior's {limit:.3g}"
                   if finite else "covariance not finite")
        verdict_ = "diverged"
    if unf > th["unstable_design_fraction"]:
        why.append(f"frozen-time closed loop (design against the estimate) unstable "
                   f"{100 * unf:.1f} % of the time")
        verdict_ = verdict_ if verdict_ != "consistent" else "unstable-design"
    if lead_after > th["lead_unstable_fraction"]:
        why.append(f"the lead, which stabilises the plant, would not stabilise the estimated model "
                   f"{100 * lead_after:.0f} % of the time after the switch")
        verdict_ = verdict_ if verdict_ != "consistent" else "unstable-design"
    if abf > th["at_bound_fraction"] or end_at_bound:
        why.append(f"estimate at a bound of its search range {100 * abf:.1f} % of the time"
                   + (" and at the end" if end_at_bound else ""))
        verdict_ = verdict_ if verdict_ != "consistent" else "at-bound"
    return {"verdict": verdict_, "criteria": crit, "reasons": why}


NOT_ESTIMATED = {"verdict": "not-estimated", "criteria": {}, "reasons": ["no estimator in the loop"]}


RECOVERY_WINDOW_S = 8.0


def event_recovery(t, e, sc, events) -> dict:
    """How the loop recovers from the first timed event: RMS error over the last 8 s of the run
    against the RMS error over the 8 s before the event (from the switch on, for an adaptive
    controller; from 1 s for the lead).

    ``ratio <= 1.15`` is the goal of an adaptive controller (within 15 % of its error before the
    change); empty without events or when the windows do not fit.
    """
    if not events or len(t) == 0:
        return {}
    t_ev = events[0]["applied_at_s"]
    start = max(sc.controller.switch_time if sc.controller.kind != "lead" else 1.0, t_ev - RECOVERY_WINDOW_S)
    before = (t >= start) & (t < t_ev)
    after = t >= t[-1] - RECOVERY_WINDOW_S
    if not before.any() or not (t[-1] - RECOVERY_WINDOW_S >= t_ev):
        return {}
    rb, ra = _rms(e[before]), _rms(e[after])
    return {"event_time_s": float(t_ev), "rms_before_event_counts": rb, "rms_last_8s_counts": ra,
            "ratio": ra / rb if rb > 0 else math.nan, "window_before_s": [float(start), float(t_ev)]}


def number(x: float | None) -> float:
    """A number of a :class:`Summary` as a float: ``None`` (not finite when written) is NaN."""
    return math.nan if x is None else float(x)


def compute_summary(result: RunResult) -> Summary:
    """The :class:`Summary` of a run (``summary.json``)."""
    rec = result.recorder
    sc = result.scenario
    t = rec.column("t_s")
    e = rec.column("beta_counts") - rec.column("ref_counts")
    sw = sc.controller.switch_time if sc.controller.kind != "lead" else math.inf
    before = (t >= min(1.0, 0.5 * sw)) & (t < sw)
    after = t >= sw
    n = len(t)
    q3, q4 = slice(n // 2, 3 * n // 4), slice(3 * n // 4, n)
    env3 = float(np.max(np.abs(e[q3]))) if n >= 8 else math.nan
    env4 = float(np.max(np.abs(e[q4]))) if n >= 8 else math.nan
    verd, crit = verdict(result.status, t, e, rec.column("u_ctrl_V"), sw, sc.controller.u_limit)
    dp = rec.column("dp_Pa")
    theta = {}
    if "theta_a1" in rec:
        k = sc.controller.order
        theta = {"a": [float(rec.column(f"theta_a{i+1}")[-1]) for i in range(k)],
                 "b": [float(rec.column(f"theta_b{i+1}")[-1]) for i in range(k)]}
    return cast(Summary, _plain({
        "scenario": sc.name,
        "description": sc.description,
        "status": result.status,
        "message": result.message,
        "fault_time_s": result.fault_time,
        "simulated_s": result.sim_time,
        "samples": int(n),
        "rms_error_before_counts": _rms(e[before]),
        "rms_error_after_counts": _rms(e[after]),
        "tracking_ratio_after_before": (_rms(e[after]) / _rms(e[before])) if before.any() and after.any() else math.nan,
        "steady_offset_counts": float(np.mean(e[q4])) if n else math.nan,
        "peak_dp_Pa": float(np.nanmax(np.abs(dp))) if n and np.isfinite(dp).any() else math.nan,
        "final_theta": theta,
        "identification": (identification(t, rec.column("id_at_bound"), rec.column("P_trace"),
                                          rec.column("id_trace_limit"), rec.column("id_unstable_design"),
                                          sw, rec.column("id_design_radius"), rec.column("id_lead_radius"))
                           if "id_at_bound" in rec else dict(NOT_ESTIMATED)),
        "verdict": verd,
        "criteria": crit,
        "stable": verd in ("tracks", "degraded"),
        "error_envelope_counts": {"third_quarter": env3, "last_quarter": env4},
        "controller_status": {k: (float(v) if isinstance(v, (int, float)) else v)
                              for k, v in result.controller_status.items()},
        "design": _plain(result.design),
        "plant": _plain(result.plant_info),
        "events": _plain(result.events),
        "event_recovery": event_recovery(t, e, sc, result.events),
        "wall_time_s": result.wall_time,
        "real_time_factor": (result.sim_time / result.wall_time) if result.wall_time > 0 else math.nan,
        "warnings": list(result.warnings),
        "offline": _plain(result.offline),
        "settings": sc.model_dump(mode="json"),
        "columns": {name: rec.units[name] for name in rec.names},
    }))


def _plain(obj):
    if isinstance(obj, dict):  # keys starting with "_" hold in-memory objects, not for JSON
        return {str(k): _plain(v) for k, v in obj.items() if not str(k).startswith("_")}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None  # strict JSON has no NaN/inf
    return obj
