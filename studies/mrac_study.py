"""MRAC against the reference model's bandwidth (paper section 6, issue 11).

The paper: MRAC "unsuccessful in obtaining a stable system unless the reference model was very
slow", possibly "due to unstable zeros". :func:`mrac_sweep` runs ``paper-mrac`` (the textbook
``B = B+ B-`` design of :mod:`controller.mrac`) for a list of ``controller.mrac_wn`` and records,
per case, the verdict (:mod:`cosim.summary`) with its criteria, the zeros of the estimated ``B``
after the switch (from the recorded ``theta_b``: magnitude range, time outside the unit circle,
the final zero), the saturation time and the model-following error.

MRAC is asked to follow its reference model, not the reference: with a slow model (``wn`` of a
few rad/s against the 1 Hz = 6.3 rad/s reference) the model's own output lags the reference by
design. Each case is therefore judged twice (issue 19):

* against the reference ``y_d``: the verdict and its ``tracking_ratio`` (:mod:`cosim.summary`);
* against the reference model's output ``y_m``: ``rms_model_error_after_counts``, the RMS of
  ``y - y_m`` from 1 s after the switch, and ``model_following_ratio``, that over the lead's RMS
  error before the switch (the yardstick of the verdict's ``tracking_ratio``);
  ``follows_model`` is true when it is at most :data:`MODEL_RATIO_MAX` (the verdict's 1.25).
  ``rms_designed_lag_counts`` is the RMS of ``y_m - y_d``: the error a perfect model follower
  would have against the reference.

``y_m = beta B-(q) / Am(q) y_d`` is evaluated with the factorisation of the estimate at each sample
(the recorded ``theta_b``: the model the design was asked to follow at that instant, a
time-varying numerator over the fixed ``Am``); ``rms_model_error_final_counts`` uses the final
estimate's factorisation for the whole run (good when the zeros have settled).
"""
from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from common.atomic import atomic_write_csv

DEFAULT_WNS = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 30.0)
#: largest model-following RMS error over the lead's RMS error before the switch of a case that
#: follows its model (the verdict's ``tracking_ratio_degraded``)
MODEL_RATIO_MAX = 1.25


def model_output(theta_b, am, yd, cfg, factor_b):
    """``y_m(k)`` of ``Am(q) y_m = beta_k B-_k(q) y_d`` with ``B-_k`` (and ``beta_k = Am(1) / B-_k(1)``,
    unit DC gain) from the estimate ``theta_b[k]`` of each sample (A&W Algorithm 3.1's model);
    an estimate that cannot be factored keeps the previous sample's numerator."""
    n_a = am.size
    num = np.r_[np.zeros(n_a - 1), 1.0] * am.sum()
    x = np.asarray(yd, dtype=float) - yd[0]
    ym = np.zeros(x.size)
    for k in range(x.size):
        row = theta_b[k]
        if np.all(np.isfinite(row)) and row[0] != 0.0:
            _, bminus, _ = factor_b(row, cfg.zero_radius, cfg.zeta_min)
            s = float(np.sum(bminus))
            if s != 0.0 and np.all(np.isfinite(bminus)):
                num = np.r_[np.zeros(n_a - bminus.size), (am.sum() / s) * bminus]
        acc = sum(num[j] * x[k - j] for j in range(num.size) if k - j >= 0)
        acc -= sum(am[i] * ym[k - i] for i in range(1, n_a) if k - i >= 0)
        ym[k] = acc
    return ym + yd[0]


def _zeros_after(rec, n, after):
    b = np.column_stack([rec.column(f"theta_b{i + 1}") for i in range(n)])[after]
    mags = []
    for row in b:
        if n == 1 or not np.all(np.isfinite(row)) or row[0] == 0.0:
            mags.append(math.nan if n > 1 else 0.0)
            continue
        mags.append(float(np.abs(np.roots(row)).max()))
    return np.array(mags)


def mrac_case(wn: float, base: str = "paper-mrac", **overrides) -> dict:
    """Run ``base`` with ``controller.mrac_wn = wn``; returns the row described in the module doc."""
    from scipy.signal import lfilter

    from controller.mrac import MRACConfig, factor_b
    from cosim.master import Master
    from cosim.scenario import load_scenario
    from cosim.summary import compute_summary, number

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario(base)
    sc.controller.mrac_wn = float(wn)
    for k, v in overrides.items():
        setattr(sc.controller, k, v)
    sc.name = f"{base}-wn{wn:g}"
    sc.outputs.plots = False
    res = Master(sc).setup().run()   # its offline analysis: not run (empty)
    s = compute_summary(res)
    rec = res.recorder
    n = sc.controller.order
    t = rec.column("t_s")
    after = t >= sc.controller.switch_time
    mags = _zeros_after(rec, n, after)
    # model-following error with the final factorisation
    cfg = MRACConfig(n=n, Ts=sc.Ts, wn=wn, zeta=sc.controller.mrac_zeta,
                     zero_radius=sc.controller.zero_radius)
    from controller.mrac import ModelReferenceAdaptive

    am = ModelReferenceAdaptive(cfg).setup().am
    b_fin = np.array(s["final_theta"]["b"]) if s.get("final_theta") else np.ones(n)
    _, bminus, zeros = factor_b(b_fin, cfg.zero_radius, cfg.zeta_min)
    beta = float(np.sum(am) / np.sum(bminus))
    num = np.r_[np.zeros(am.size - bminus.size), beta * bminus]
    yd = rec.column("ref_counts")
    y0 = yd[0]
    ym = lfilter(num, am, yd - y0) + y0
    em_final = rec.column("beta_counts") - ym
    thb = np.column_stack([rec.column(f"theta_b{i + 1}") for i in range(n)])
    ym_k = model_output(thb, am, yd, cfg, factor_b)
    em = rec.column("beta_counts") - ym_k
    judged = after & (t >= sc.controller.switch_time + 1.0)
    rms_m = float(np.sqrt(np.mean(em[judged] ** 2)))
    cst = s["controller_status"]
    crit = s["criteria"]
    fin = [complex(z) for z in zeros]
    return {
        "mrac_wn": float(wn),
        "model_bandwidth_hz": float(wn) / (2 * math.pi),
        "verdict": s["verdict"],
        "status": s["status"],
        "rms_error_before_counts": s["rms_error_before_counts"],
        "rms_error_after_counts": s["rms_error_after_counts"],
        "rms_model_error_after_counts": rms_m,
        "model_following_ratio": rms_m / number(s["rms_error_before_counts"]),
        "follows_model": bool(rms_m <= MODEL_RATIO_MAX * number(s["rms_error_before_counts"])),
        "rms_designed_lag_counts": float(np.sqrt(np.mean((ym_k - yd)[judged] ** 2))),
        "rms_model_error_final_counts": float(np.sqrt(np.mean(em_final[judged] ** 2))),
        "tracking_ratio": crit["tracking_ratio"],
        "excursion_ratio": crit["excursion_ratio"],
        "envelope_growth": crit["envelope_growth"],
        "saturation_fraction": crit["saturation_fraction"],
        "zero_abs_min": float(np.nanmin(mags)) if np.isfinite(mags).any() else math.nan,
        "zero_abs_median": float(np.nanmedian(mags)) if np.isfinite(mags).any() else math.nan,
        "zero_abs_max": float(np.nanmax(mags)) if np.isfinite(mags).any() else math.nan,
        "time_zero_outside_unit_circle": float(np.mean(mags > 1.0)) if mags.size else math.nan,
        "final_zeros": ";".join(f"{z.real:.4f}{z.imag:+.4f}j" for z in fin),
        "final_zero_margin": 1.0 - max((abs(z) for z in fin), default=0.0),
        "n_cancelling": cst.get("n_cancelling"),
        "n_fallbacks": cst.get("n_fallbacks"),
        "reasons": "; ".join(crit["reasons"]),
        # the estimator's own health, when the summary judges it (issue 19)
        "identification": (s.get("identification") or {}).get("verdict"),
    }


def mrac_sweep(wns=DEFAULT_WNS, out_dir=None, **overrides) -> list[dict]:
    """:func:`mrac_case` for every ``wn``; with ``out_dir`` also writes ``mrac_sweep.csv``."""
    rows = [mrac_case(w, **overrides) for w in wns]
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_csv(out / "mrac_sweep.csv", rows)
    return rows
