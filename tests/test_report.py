"""The reproduction report: its model rows are measured, and the whole report reads earlier runs."""
import json

import pytest

from studies.report import _model_rows, fig4_wander, fig4_wanders


def test_model_rows_carry_measured_numbers():
    rows = {r[0].split(":")[0]: r for r in _model_rows()}
    assert set(rows) == {"eq. 10", "eq. 18", "Fig. 4"}
    tau = rows["eq. 10"]
    # the ratio was made by the choice of the cylinder geometry: calibrated, not reproduced
    assert tau[3] == "calibrated" and "ratio 0.54" in tau[2] and "calibration" in tau[4]
    assert "gain ratio" in rows["eq. 18"][2] and rows["eq. 18"][3] == "partly"
    # Fig. 4 under both start-up conventions, and a conclusion only where they agree
    f4 = rows["Fig. 4"]
    assert "zero-filled start" in f4[2] and "measured start" in f4[2]
    assert "depends on the start-up convention" in f4[4]


def test_fig4_wander_is_deterministic_and_shows_the_encoder_with_rich_excitation():
    from studies.report import FIG4_RICH, STARTUPS, encoder_label

    a = fig4_wander({"duration": 4.0}, 2)
    assert a == fig4_wander({"duration": 4.0}, 2)
    W = fig4_wanders({"duration": 6.0, "reference.components": FIG4_RICH}, (2,))
    for st in STARTUPS:   # truncation dominates the wander once the excitation is rich, either start
        q, c = W[(2, st)]
        assert q > 2 * c and encoder_label(q, c) == "the encoder"
    json.dumps([a, list(W.values())])


def test_fig4_start_up_conventions_disagree_on_the_paper_excitation():
    """With the paper's 2 + 50 Hz the cause of the wander flips with the start-up convention
    (measured: zero-filled 0.80 vs 1.17 unquantised, measured-regressor start 1.35 vs 0.19), which
    is why the report states no cause there."""
    from studies.report import encoder_label

    W = fig4_wanders({}, (2,))
    assert encoder_label(*W[(2, "zero-filled")]) != encoder_label(*W[(2, "measured")])


def test_rls_history_measured_start_skips_the_zero_filled_regressors():
    import numpy as np

    from studies.report import rls_history

    rng = np.random.default_rng(1)
    u = rng.standard_normal(200)
    y = np.zeros(200)
    y[:2] = 5.0, 4.0
    for k in range(2, 200):
        y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + 0.5 * u[k - 1] + 0.3 * u[k - 2]
    hz, hm = rls_history(u, y, 2, 1.0, "zero-filled"), rls_history(u, y, 2, 1.0, "measured")
    assert np.all(hm[:2] == 0.0) and not np.all(hz[1] == 0.0)   # no update before sample 2
    np.testing.assert_allclose(hm[-1], [-1.5, 0.7, 0.5, 0.3], atol=1e-6)


def test_trailing_rms_is_causal_and_not_zero_padded():
    """recovery.png's moving RMS: centred and zero-padded windows rose before an event and fell
    in the last second; the trailing window does neither."""
    import numpy as np

    from cosim.recovery import trailing_rms

    e = np.r_[np.zeros(100), np.full(100, 3.0)]
    r = trailing_rms(e, 20)
    assert np.all(r[:100] == 0.0)                  # nothing before the step
    assert np.allclose(r[119:], 3.0)               # full level to the very end
    assert np.allclose(r[100:119], 3.0 * np.sqrt(np.arange(1, 20) / 20))


def test_recovery_against_the_no_event_run():
    import numpy as np

    from cosim.recovery import recovery

    t = np.arange(0, 40, 0.01)
    e0 = 10 * np.sin(2 * np.pi * t)
    burst = np.where((t >= 20) & (t < 23), 30 * np.exp(-(t - 20)), 0.0)
    r = recovery(t, e0 + burst, t, e0, 20.0)
    assert r["peak_after_counts"] > 30 and r["peak_after_no_event_counts"] == np.max(np.abs(e0[t >= 20]))
    assert 0.5 < r["time_back_s"] < 5.0            # back within the no-event band after the burst
    assert abs(r["rms_ratio_end"] - 1.0) < 1e-9    # same error over the last 8 s
    assert recovery(t, e0, t, e0, 20.0)["time_back_s"] == 0.0
    assert recovery(t, 1.5 * e0, t, e0, 20.0)["time_back_s"] is None   # never back


def test_readme_comparison_catches_wrong_numbers_and_text():
    from studies.readme_numbers import KEYS, compare

    fresh = {k: "RMS ratio 0.53 at 21 angles, order 2 at 100-900" for k in KEYS}
    assert compare(dict(fresh), fresh) == []
    near = dict(fresh, verdict="RMS ratio 0.56 at 21 angles, order 2 at 100-900")   # within the tolerance
    assert compare(near, fresh) == []
    for wrong in ("RMS ratio 0.87 at 21 angles, order 2 at 100-900",     # a decimal far off
                  "RMS ratio 0.53 at 20 angles, order 2 at 100-900",     # a whole number differs
                  "RMS ratio 0.53 at 21 angles, order 2 at 100-1000",
                  "RMS ratio 0.53 at 21 angles, order 3 at 100-900",
                  "RMS ratio 0.53 at 21 angles, order 2 from 100 to 900"):   # the words differ
        assert compare(dict(fresh, verdict=wrong), fresh), wrong
    assert compare({}, fresh)                                              # a block missing


@pytest.mark.slow
def test_readme_numbers_are_what_a_run_gives(tmp_path):
    """Every generated paragraph of the README (Fig. 5, the order rule, the verdicts, the events,
    MRAC) against a fresh run: the same words, whole numbers equal and decimals within 20 % (one
    closed-loop trajectory through the 1-count encoder moves by a few % with 1e-9 perturbations or
    another CPU's libm; README.md is regenerated with `python -m studies.readme_numbers RESULTS
    --write README.md`)."""
    from pathlib import Path

    from studies.readme_numbers import compare, measure, readme_paragraphs, render

    readme = readme_paragraphs((Path(__file__).resolve().parents[1] / "README.md").read_text())
    bad = compare(readme, render(measure(tmp_path)))
    assert not bad, "\n".join(bad)


def test_mrac_model_output_with_a_fixed_estimate_is_the_reference_model():
    """With the same estimate at every sample the time-varying model output is the fixed filter
    beta B- / Am of Astrom & Wittenmark's Algorithm 3.1 (unit DC gain)."""
    import numpy as np
    from scipy.signal import lfilter

    from controller.mrac import MRACConfig, ModelReferenceAdaptive, factor_b
    from studies.mrac_study import model_output

    cfg = MRACConfig(n=2, Ts=1 / 91, wn=6.0, zeta=0.8)
    am = ModelReferenceAdaptive(cfg).setup().am
    b = np.array([0.4, 1.3])                  # zero at -3.25: kept in B-
    _, bminus, _ = factor_b(b, cfg.zero_radius, cfg.zeta_min)
    yd = 600 + 70 * np.sin(2 * np.pi * np.arange(400) / 91)
    ym = model_output(np.tile(b, (400, 1)), am, yd, cfg, factor_b)
    num = np.r_[np.zeros(am.size - bminus.size), am.sum() / bminus.sum() * bminus]
    np.testing.assert_allclose(ym, lfilter(num, am, yd - yd[0]) + yd[0], atol=1e-9)
    step = model_output(np.tile(b, (2000, 1)), am, np.r_[0.0, np.ones(1999)], cfg, factor_b)
    assert abs(step[-1] - 1.0) < 1e-6         # unit DC gain


def _summary(verdict="tracks", tr=0.5, exc=1.2, sat=0.0, **extra):
    return {"verdict": verdict, "rms_error_after_counts": 20.0, "rms_error_before_counts": 30.0,
            "criteria": {"tracking_ratio": tr, "excursion_ratio": exc, "saturation_fraction": sat,
                         "envelope_growth": 0.9, "reasons": []},
            "settings": {"controller": {"switch_time": 5.0}, "duration": 20.0}, **extra}


def test_rows_say_what_their_numbers_say():
    """The rows are built from the run's numbers, not fixed strings: different numbers, different
    words (the old Figs. 6-7 row said "excursions grow ~1.3x" whatever was measured)."""
    import numpy as np

    from studies.report import _event_row, _figs67_row, _gravity_row, _mrac_row

    t = np.arange(0, 20, 1 / 91)
    ser = {"t": t, "e": np.where(t < 5, 30.0, 20.0)}
    row = _figs67_row(_summary(exc=1.11), _summary(exc=2.22, identification={"verdict": "at-bound"}), ser, ser)
    assert "1.11" in row[4] and "2.22" in row[4] and "1.3x" not in row[4]
    assert "ratio 0.67 (fig6)" in row[2]                       # equal 4 s windows: 20 / 30
    assert "identification at-bound" in row[2]
    assert _gravity_row({"gravity": [-5, -4, -6, -5], "none": [-1, 0, -2, -1]})[3] == "calibrated"
    assert _gravity_row({"gravity": [-5, -1, -6, -5], "none": [-1, 0, -2, -1]})[3] == "partly"

    def ev(peak_ratio, back):
        return {"peak_after_counts": 50.0 * peak_ratio, "peak_after_no_event_counts": 50.0, "peak_ratio": peak_ratio,
                "window_s": 2.0, "tail_s": 8.0, "band_counts": 30.0, "band_limit_counts": 33.0,
                "max_trailing_rms_after_counts": 31.0, "time_back_s": back, "rms_end_counts": 20.0,
                "rms_end_no_event_counts": 20.0, "rms_ratio_end": 1.0, "summary_ratio": 0.9,
                "summary_ratio_no_event": 0.9}
    m = {"what": "p_supply 6 -> 4.5 bar", "event_time_s": 20.0, "adaptive": ev(1.0, 0.0), "lead": ev(1.05, 0.0)}
    assert _event_row("supply-drop", m)[3] == "not tested"     # the lead is not disturbed
    m["lead"] = ev(2.0, None)
    assert _event_row("supply-drop", m)[3] == "goal met"
    m["adaptive"] = ev(1.5, None)
    assert _event_row("supply-drop", m)[3] == "goal missed"

    def mr(wn, follows, verdict):
        return {"mrac_wn": wn, "verdict": verdict, "tracking_ratio": 2.0, "rms_model_error_after_counts": 10.0,
                "model_following_ratio": 0.5 if follows else 5.0, "follows_model": follows,
                "rms_designed_lag_counts": 50.0, "zero_abs_median": 1.1, "time_zero_outside_unit_circle": 0.9}
    assert _mrac_row([mr(0.5, False, "degraded"), mr(8, True, "degraded")])[3] == "not"
    assert _mrac_row([mr(0.5, True, "tracks"), mr(8, False, "unstable")])[3] == "reproduced"


def test_exact_plant_row_is_solved_only_within_5_percent_and_off_bounds():
    """The exact-plant row says 'solved' only when the recommended estimator's worst tau/J_hat
    samples and a_i are within 5 % and it never sat at a bound; its numbers are the rows' own."""
    from studies.report import _exact_row

    def row(est, order, ok, bound, rms, tau=0.5):
        return dict(estimator=est, order=order, forgetting=0.999, tau_err_pct=tau, J_err_pct=0.0, a_err_pct=0.4,
                    at_bound_pct=bound, rms_after=rms, tau_worst_pct=1.6, J_worst_pct=0.1, within_5pct=ok)
    good = [row("robust", 3, True, 0.0, 18.6), row("rls", 2, True, 0.0, 15.5)]
    r = _exact_row(good)
    assert r[3] == "solved" and "tau +0.5 %" in r[2] and "18.6 vs 15.5" in r[4] and "worse than" in r[4]
    assert _exact_row([row("robust", 3, False, 0.0, 18.6), good[1]])[3] == "not"
    assert _exact_row([row("robust", 3, True, 2.0, 18.6), good[1]])[3] == "not"
