"""The reproduction report: its model rows are measured, and the whole report reads earlier runs."""
import json

from cosim.report import _model_rows, fig4_wander


def test_model_rows_carry_measured_numbers():
    rows = {r[0].split(":")[0]: r for r in _model_rows()}
    assert set(rows) == {"eq. 10", "eq. 18", "Fig. 4"}
    tau = rows["eq. 10"]
    assert tau[3] == "reproduced" and "ratio 0.54" in tau[2] and "calibration" in tau[4]
    assert "gain ratio" in rows["eq. 18"][2] and rows["eq. 18"][3] == "partly"


def test_fig4_wander_is_deterministic_and_shows_the_encoder_with_rich_excitation():
    from cosim.report import FIG4_RICH

    a = fig4_wander({"duration": 4.0}, 2)
    assert a == fig4_wander({"duration": 4.0}, 2)
    q, c = fig4_wander({"duration": 6.0, "reference.components": FIG4_RICH}, 2)
    assert q > 2 * c      # truncation dominates the wander once the excitation is rich
    json.dumps([a, q, c])
