"""The reproduction report: its model rows are measured, and the whole report reads earlier runs."""
import json

import pytest

from cosim.report import _model_rows, fig4_wander, fig4_wanders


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
    from cosim.report import FIG4_RICH, STARTUPS, encoder_label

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
    from cosim.report import encoder_label

    W = fig4_wanders({}, (2,))
    assert encoder_label(*W[(2, "zero-filled")]) != encoder_label(*W[(2, "measured")])


def test_rls_history_measured_start_skips_the_zero_filled_regressors():
    import numpy as np

    from cosim.report import rls_history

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
    from cosim.readme_numbers import KEYS, compare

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
    another CPU's libm; README.md is regenerated with `python -m cosim.readme_numbers RESULTS
    --write README.md`)."""
    from pathlib import Path

    from cosim.readme_numbers import compare, measure, readme_paragraphs, render

    readme = readme_paragraphs((Path(__file__).resolve().parents[1] / "README.md").read_text())
    bad = compare(readme, render(measure(tmp_path)))
    assert not bad, "\n".join(bad)


def test_mrac_model_output_with_a_fixed_estimate_is_the_reference_model():
    """With the same estimate at every sample the time-varying model output is the fixed filter
    beta B- / Am of Astrom & Wittenmark's Algorithm 3.1 (unit DC gain)."""
    import numpy as np
    from scipy.signal import lfilter

    from controller.mrac import MRACConfig, ModelReferenceAdaptive, factor_b
    from cosim.mrac_study import model_output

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
