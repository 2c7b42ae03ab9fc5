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


def test_log_axis_labels_are_matplotlibs_written_with_superscripts():
    """The per-run figures label a log axis as matplotlib does (same ticks labelled, 10^n, c x 10^n),
    in Unicode instead of mathtext."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import LogFormatterSciNotation

    from cosim.plots import _plain_log_labels

    fig = Figure()
    ax = fig.subplots()
    ax.semilogy([0.0, 1.0], [1e-3, 3e4])
    _plain_log_labels(ax)
    plain = {"\u2070": "0", "\u00b9": "1", "\u00b2": "2", "\u00b3": "3", "\u2074": "4", "\u2075": "5",
             "\u2076": "6", "\u2077": "7", "\u2078": "8", "\u2079": "9", "\u207b": "-"}
    for ours, ref in ((ax.yaxis.get_major_formatter(), LogFormatterSciNotation(10.0)),
                      (ax.yaxis.get_minor_formatter(), LogFormatterSciNotation(10.0, labelOnlyBase=False))):
        ref.set_axis(ax.yaxis)
        for v in (1e-3, 1e-2, 1.0, 10.0, 2e3, 5e-2, 3e4, 1e4):
            want = ref(v)
            got = ours(v)
            assert "$" not in got
            if not want:
                assert got == ""
                continue
            # $\mathdefault{10^{-3}}$ -> 10⁻³, $\mathdefault{2\times10^{3}}$ -> 2×10³: the same text
            expected = (want.removeprefix("$\\mathdefault{").removesuffix("}$").replace("\\times", "\u00d7")
                        .replace("^{", "").replace("}", ""))
            assert "".join(plain.get(c, c) for c in got) == expected, (v, want, got)
    assert ax.yaxis.get_major_formatter()(1e-3) == "10\u207b\u00b3"
    assert ax.yaxis.get_minor_formatter()(2e3) == "2\u00d710\u00b3"
