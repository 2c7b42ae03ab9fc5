"""The run verdict (cosim.summary.verdict) on synthetic records, and the run command's exit code."""
import math

import numpy as np

from pneumo_cli.commands.run import exit_code
from cosim.summary import VERDICT_THRESHOLDS, verdict

T = 1 / 91
t = np.arange(int(20 / T)) * T
ref_e = 30 * np.sin(2 * np.pi * 1.0 * t)          # a lead-like error, +-30 counts


def _u(level=1.0):
    return level * np.sin(2 * np.pi * 1.0 * t)


def test_tracks_when_no_worse_than_the_lead():
    e = np.where(t < 5, ref_e, 0.8 * ref_e)
    v, c = verdict("ok", t, e, _u(), 5.0, 10.0)
    assert v == "tracks" and c["reasons"] == []
    assert math.isclose(c["tracking_ratio"], 0.8, rel_tol=1e-3)
    assert math.isclose(c["excursion_ratio"], 0.8, rel_tol=1e-3)


def test_degraded_by_tracking_or_excursions():
    v, c = verdict("ok", t, np.where(t < 5, ref_e, 2.0 * ref_e), _u(), 5.0, 10.0)
    assert v == "degraded" and c["tracking_ratio"] > VERDICT_THRESHOLDS["tracking_ratio_degraded"]
    # RMS no worse but rare excursions 3x the lead's worst
    e = np.where(t < 5, ref_e, 0.7 * ref_e)
    e[(t > 12) & (t < 12.05)] = 90.0
    v, c = verdict("ok", t, e, _u(), 5.0, 10.0)
    assert v == "degraded" and c["excursion_ratio"] > 2.0 and c["tracking_ratio"] < 1.25


def test_unstable_when_growing_or_saturated():
    grow = ref_e * np.exp(np.maximum(t - 5, 0) / 4.0) / 20
    grow[t < 5] = ref_e[t < 5]
    v, c = verdict("ok", t, grow, _u(), 5.0, 10.0)
    assert v == "unstable" and c["envelope_growth"] > 1.5
    # bounded, but bang-bang at the limits half of the time after the switch
    u = np.where(t >= 5, 10.0 * np.sign(np.sin(2 * np.pi * 3 * t)), _u())
    v, c = verdict("ok", t, np.where(t < 5, ref_e, 1.1 * ref_e), u, 5.0, 10.0)
    assert v == "unstable" and c["saturation_fraction"] > 0.9
    u = np.where((t >= 5) & (t < 5.5), 10.0, _u())   # 3 % of the time: degraded only
    v, c = verdict("ok", t, np.where(t < 5, ref_e, ref_e), u, 5.0, 10.0)
    assert v == "degraded" and 0.02 < c["saturation_fraction"] < 0.25


def test_fault_overrides_and_lead_only_runs():
    assert verdict("fault", t, ref_e, _u(), 5.0, 10.0)[0] == "fault"
    v, c = verdict("ok", t, ref_e, _u(), math.inf, 10.0)
    assert v == "tracks" and c["tracking_ratio"] != c["tracking_ratio"]   # nan: no reference


def test_exit_code_follows_the_verdict():
    assert exit_code({"status": "ok", "verdict": "tracks"}) == 0
    assert exit_code({"status": "ok", "verdict": "degraded"}) == 0
    assert exit_code({"status": "ok", "verdict": "unstable"}) == 1
    assert exit_code({"status": "fault", "verdict": "fault"}) == 1


def test_error_spectrum_share_measures_power_above_the_cut():
    from studies.report import error_spectrum_share

    e = 30 * np.sin(2 * np.pi * 1.0 * t) + 3 * np.sin(2 * np.pi * 20.0 * t)
    share = error_spectrum_share(t, e, t_from=6.0, f_cut=5.0, Ts=T)
    assert abs(share - 9 / 909) < 2e-3          # power ratio 3^2 / (30^2 + 3^2)
    assert error_spectrum_share(t, 30 * np.sin(2 * np.pi * 1.0 * t), Ts=T) < 1e-3


# --------------------------------------------------------------------------- identification (issue 19)
def _ident(**over):
    from cosim.summary import identification

    cols = dict(at_bound=np.zeros_like(t), trace=np.full_like(t, 10.0), trace_limit=np.full_like(t, 100.0),
                unstable=np.zeros_like(t))
    cols.update(over)
    return identification(t, cols["at_bound"], cols["trace"], cols["trace_limit"], cols["unstable"], 5.0)


def test_identification_verdicts():
    ok = _ident()
    assert ok["verdict"] == "consistent" and ok["reasons"] == []
    assert set(ok["criteria"]) >= {"at_bound_fraction", "trace_P_max", "unstable_design_fraction", "thresholds"}
    bound = _ident(at_bound=(t > 15).astype(float))
    assert bound["verdict"] == "at-bound" and bound["criteria"]["at_bound_fraction"] > 0.05
    # a bound only at start-up (before 1 s) does not count; at the last sample it does
    assert _ident(at_bound=(t < 0.9).astype(float))["verdict"] == "consistent"
    end = np.zeros_like(t)
    end[-1] = 1.0
    assert _ident(at_bound=end)["verdict"] == "at-bound"
    div = _ident(trace=np.where(t > 10, 1e3, 10.0))
    assert div["verdict"] == "diverged" and div["criteria"]["trace_P_max"] == 1e3
    assert _ident(trace=np.where(t > 10, math.nan, 10.0))["verdict"] == "diverged"
    uns = _ident(unstable=(t > 18).astype(float))
    assert uns["verdict"] == "unstable-design" and 0.05 < uns["criteria"]["unstable_design_fraction"] < 0.15
    # several at once: the first in the order diverged, unstable-design, at-bound; all reasons listed
    both = _ident(unstable=(t > 18).astype(float), at_bound=(t > 15).astype(float))
    assert both["verdict"] == "unstable-design" and len(both["reasons"]) == 2
    # the lead against the estimate before the switch is reported, not judged
    from cosim.summary import identification

    lead = identification(t, 0 * t, 10 + 0 * t, 100 + 0 * t, 0 * t, 5.0, radius=np.where(t < 3, 1.2, 0.9))
    assert lead["verdict"] == "consistent"
    assert abs(lead["criteria"]["lead_unstable_on_estimate_fraction"] - 0.5) < 0.01   # 1-3 s of 1-5 s
    # the lead (which stabilises the plant) unstable around the estimate after the switch: judged
    bad = identification(t, 0 * t, 10 + 0 * t, 100 + 0 * t, 0 * t, 5.0, lead_radius=np.where(t > 10, 1.1, 0.95))
    assert bad["verdict"] == "unstable-design" and "lead" in bad["reasons"][0]
    assert 0.6 < bad["criteria"]["lead_unstable_on_estimate_after_switch_fraction"] < 0.7
    early = identification(t, 0 * t, 10 + 0 * t, 100 + 0 * t, 0 * t, 5.0, lead_radius=np.where(t < 5, 1.1, 0.95))
    assert early["verdict"] == "consistent"
    # a trace never recorded (MRAC before) is not judged
    assert _ident(trace=np.full_like(t, math.nan))["verdict"] == "consistent"


def test_lead_only_verdict_says_what_it_was_judged_against_and_its_line_prints_one_rms():
    from cosim.runner import summary_line

    v, c = verdict("ok", t, ref_e, _u(), math.inf, 10.0)
    assert c["judged_against"] == "envelope and saturation only (lead-only run)"
    assert "lead" in verdict("ok", t, ref_e, _u(), 5.0, 10.0)[1]["judged_against"]
    s = {"scenario": "x", "status": "ok", "message": "", "rms_error_before_counts": 55.8,
         "rms_error_after_counts": math.nan, "steady_offset_counts": -15.3, "verdict": v, "criteria": c,
         "identification": {"verdict": "not-estimated", "criteria": {}, "reasons": ["no estimator"]},
         "settings": {"controller": {"kind": "lead"}}, "real_time_factor": 60.0}
    line = summary_line(s)
    assert "before/after" not in line and "RMS error 55.8 counts" in line and "identification not-estimated" in line
    s.update(settings={"controller": {"kind": "adaptive"}}, rms_error_after_counts=20.0,
             identification={"verdict": "at-bound", "criteria": {}, "reasons": ["estimate at a bound"]})
    line = summary_line(s)
    assert "before/after switch 55.8/20.0" in line and "identification at-bound (estimate at a bound)" in line
