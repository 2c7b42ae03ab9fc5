"""What a reader sees on the figures and in 'fmu info': the switch marked, units, colour bars,
bounds without FMI's placeholders."""
import sys

import models
from cosim.plots import fig_lattice_compare
from studies.study import _plot_poles_zeros
from fmu.describe import _fmt_range


def test_fmu_info_range_leaves_out_the_placeholders():
    assert _fmt_range(5e-324, None) == "> 0"                      # not 'min = 4.94066e-324'
    assert _fmt_range(-sys.float_info.max, sys.float_info.max) == ""
    assert _fmt_range(float("-inf"), 2.0) == "<= 2"
    assert _fmt_range(1.0, 1.67) == "[1, 1.67]"
    assert _fmt_range(1e5, None) == ">= 100000"


def test_lattice_orders_has_the_unit_and_a_figure_title():
    fig = fig_lattice_compare({"beta = 600": {"1": 10.0, "2": 2.0}, "beta = 200": {"1": 12.0, "2": 3.0}},
                              "paper-fig5: J_N against model order (eq. 15)")
    assert fig.get_suptitle().startswith("paper-fig5")
    assert [a.get_ylabel() for a in fig.axes] == ["J_N [counts^2]"] * 2
    assert [a.get_title() for a in fig.axes] == ["beta = 600", "beta = 200"]


def test_poles_zeros_has_a_colour_bar_for_beta(tmp_path, monkeypatch):
    import studies.study as study

    figs = []
    monkeypatch.setattr(study, "save_figure", lambda fig, path, **k: figs.append(fig))
    lins = [(lin, lin.discrete()) for lin in (models.linearize(b) for b in (300, 900))]
    _plot_poles_zeros(lins, tmp_path / "pz.png")
    labels = [a.get_ylabel() for a in figs[0].axes]
    assert "beta [counts]" in labels and len(figs[0].axes) == 3     # two panels and the colour bar
