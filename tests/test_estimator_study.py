"""The estimator study (issue 12) and the order-3 closed loop with the recommended estimator."""
import csv
import math

from studies.estimator_study import FIELDS, StudyCase, closed_loop, study


def test_study_writes_csv_and_plot_and_is_deterministic(tmp_path):
    cases = [StudyCase("section5", "rls", 3, 1, "sine", 8.0, 0),
             StudyCase("section5", "structured", 3, 1000, "multisine", 24.0, 0),
             StudyCase("builtin", "bcls", 2, 1, "sine", 8.0, 0)]
    rows = study(tmp_path / "a", cases)
    again = study(tmp_path / "b", cases, plot=False)
    assert (tmp_path / "a" / "estimator_study.png").stat().st_size > 0
    with open(tmp_path / "a" / "estimator_study.csv") as fh:
        read = list(csv.DictReader(fh))
    assert list(read[0]) == FIELDS and len(read) == 3
    for r1, r2 in zip(rows, again):
        assert r1["fr_bias"] == r2["fr_bias"] and r1["a_final"] == r2["a_final"]
    # a 1000x finer encoder: the structured estimate is close to the exact ZOH model
    assert rows[1]["fr_bias"] < 0.01 and rows[1]["coef_bias"] < 0.01
    # the paper's RLS at order 3 behind the 1-count encoder is far from it (issue 12)
    assert rows[0]["coef_bias"] > 0.5


def test_recommended_estimator_makes_order_3_work_on_the_exact_section5_plant(tmp_path):
    """Paper-order3 set-up on the exact eq. 18 plant, 1-count truncating encoder, 40 s."""
    cases = [StudyCase("section5", name, 3, 1, "sine", 40.0, 0, loop="adaptive")
             for name in ("rls", "robust")]
    rls, robust = study(tmp_path, cases, plot=False)
    assert robust["rms_after"] < 24.0
    assert robust["rms_after"] < robust["rms_before"]
    assert rls["rms_after"] > 2 * robust["rms_after"]


def test_exact_plant_table_pem_within_5_percent_and_tracks_like_paper_fig7():
    """Issue 19's goal on the exact section-5 plant (sine 70 @ 1 Hz + square 20 @ 0.3 Hz, 30 s,
    1-count truncation, adaptive order 3 from 5 s): the recommended estimator gets tau, J_hat and
    every a_i within 5 % over the last 10 s, never at a bound, and tracks at least as well as
    paper-fig7 (RMS 24.2 counts after the switch on the built-in plant, README). Two sub-count start
    offsets (seeds), each must pass: measured |tau| error 0.1-0.5 %, J_hat < 0.05 %, RMS 18.6. The
    structured bias-compensated LS (the former "robust") fails the 5 % test and its table row shows
    it at the search bound."""
    from studies.estimator_study import exact_plant, format_exact

    for seed in (0, 1):
        pem, st = exact_plant(("robust", "structured"), seed=seed)
        assert pem["within_5pct"], format_exact([pem])
        assert abs(pem["tau_err_pct"]) < 5 and abs(pem["J_err_pct"]) < 5 and pem["a_err_pct"] < 5
        assert pem["at_bound_pct"] == 0.0 and pem["trace_over_limit_pct"] == 0.0
        assert pem["rms_after"] <= 24.2
        assert not st["within_5pct"] and st["at_bound_pct"] > 0


def test_paper_order3_with_the_robust_estimator_on_the_builtin_plant():
    """Built-in plant FMU, paper-order3 set-up, 60 s with the recommended estimator: the loop tracks
    better than the lead before the switch (measured 25.8 against 29.5 counts). Section 5's model
    alone (``pem``) is not enough there: the built-in plant linearised at beta = 600 has a pole at
    -8.8 rad/s that section 5 leaves out (gain 0.63x, phase +52 deg against the reduced model at
    1 Hz); ``pem`` then wants no lag at all and sits at its lower tau bound (test_events)."""
    (row,) = closed_loop(("robust",), duration=60.0)
    assert row["status"] == "ok" and row["stable"]
    assert math.isfinite(row["rms_after"]) and row["rms_after"] < row["rms_before"]
