"""Metrics of a run for ``summary.json``.

* ``rms_error_before_counts`` / ``rms_error_after_counts``: RMS of ``beta - y_d`` before and after
  the controller's switch time (lead vs. adaptive), skipping the first second of start-up;
* ``steady_offset_counts``: mean of ``beta - y_d`` over the last quarter of the run (for a sine
  reference this is the gravity offset of the paper's Fig. 6-7);
* ``tracking_ratio_after_before``: the ratio of the two; above ~2 the adaptive loop is worse than
  the lead (the paper's order-3 and MRAC experiences) even when it stays bounded;
* ``peak_dp_Pa``: largest ``|p_a - p_b|``;
* ``stable``: the run ended without a fault and the error envelope of the last quarter is not
  growing: ``max|e|`` over the last quarter <= 1.5 x that of the third quarter + 5 counts.
"""
from __future__ import annotations

import math

import numpy as np


def _rms(x):
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else math.nan


def compute_summary(result) -> dict:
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
    stable = result.status == "ok" and (not math.isfinite(env3) or env4 <= 1.5 * env3 + 5.0)
    dp = rec.column("dp_Pa")
    theta = {}
    if "theta_a1" in rec:
        k = sc.controller.order
        theta = {"a": [float(rec.column(f"theta_a{i+1}")[-1]) for i in range(k)],
                 "b": [float(rec.column(f"theta_b{i+1}")[-1]) for i in range(k)]}
    return _plain({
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
        "stable": bool(stable),
        "error_envelope_counts": {"third_quarter": env3, "last_quarter": env4},
        "controller_status": {k: (float(v) if isinstance(v, (int, float)) else v)
                              for k, v in result.controller_status.items()},
        "design": _plain(result.design),
        "plant": _plain(getattr(result, "plant_info", {}) or {}),
        "wall_time_s": result.wall_time,
        "real_time_factor": (result.sim_time / result.wall_time) if result.wall_time > 0 else math.nan,
        "warnings": list(result.warnings),
        "offline": _plain(result.offline),
        "settings": sc.model_dump(mode="json"),
        "columns": {name: rec.units[name] for name in rec.names},
    })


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
