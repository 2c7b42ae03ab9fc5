"""The estimator study (issue 12) and the order-3 closed loop with the recommended estimator."""
import csv
import math

from cosim.estimator_study import FIELDS, StudyCase, closed_loop, study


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


def test_paper_order3_with_the_robust_estimator_tracks_over_60_s():
    """Built-in plant FMU, paper-order3 (midstroke, 4000 counts/rev, truncation, order 3,
    default forgetting and poles), 60 s: at least as good as paper-fig7's order-2 design
    (RMS after the switch 24.2 counts)."""
    (row,) = closed_loop(("robust",), duration=60.0)
    assert row["status"] == "ok" and row["stable"]
    assert math.isfinite(row["rms_after"]) and row["rms_after"] <= 24.0
    assert row["rms_after"] < row["rms_before"]
