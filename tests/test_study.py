"""The linearisation study along the stroke (cosim/study.py) without the lattice runs."""
import json

from cosim.study import run_study


def test_study_writes_its_files_and_the_lead_margins(tmp_path):
    s = run_study([200, 600, 1000], tmp_path, lattice=False)
    assert sorted(s["plots"]) == ["bode.png", "poles_zeros.png", "tau.png"]
    for name in ("study.csv", "study.json", "bode.png"):
        assert (tmp_path / name).stat().st_size > 500
    rows = {r["beta_counts"]: r for r in json.loads((tmp_path / "study.json").read_text())["rows"]}
    # the fixed lead (designed for 45 deg on the reduced model at midstroke) keeps the full plant
    # stable with margin along the stroke: the full plant has more phase than eq. 18 near 2 Hz
    for r in rows.values():
        assert 30.0 < r["lead_phase_margin_deg"] < 90.0
        assert r["lead_gain_margin_dB"] > 6.0
        assert 1.0 < r["lead_crossover_hz"] < 2.5
    # tau shortens towards the end of the stroke (eq. 10: tau ~ s (1 - s))
    assert rows[200]["tau_s"] < rows[600]["tau_s"]
