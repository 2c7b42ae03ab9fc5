"""cosim.draw_once: the per-run figures measure each axis's ticks and lay out each legend once a
draw, and give the same file, byte for byte, as matplotlib's own axes and legends (the classes put
back) drawing the same figure."""
from __future__ import annotations

import numpy as np
import pytest
from matplotlib.axis import Axis

from common.atomic import save_figure
from cosim import plots
from cosim.draw_once import _LayoutOnce, _LegendOnce, _TickBoxesOnce, _tree
from cosim.draw_once import matplotlib_classes as _plain
from cosim.figure_jobs import Columns


def _columns(seed: int, t_end: float = 6.0) -> Columns:
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, t_end, 0.01)
    cols = {"t_s": t, "ref_counts": 800 + 300 * np.sign(np.sin(2 * t)), "u_dac_V": 3 * rng.normal(size=t.size),
            "u_ctrl_V": rng.normal(size=t.size), "dp_Pa": 2e5 * np.sin(t), "dp_cmd_Pa": 2e5 * np.cos(t),
            "P_trace": 1e4 * np.exp(-2 * t)}
    cols["beta_counts"] = cols["ref_counts"] + rng.normal(0, 30, t.size)
    for i in (1, 2):
        cols[f"theta_a{i}"] = 0.3 * i + 0.02 * rng.normal(size=t.size)
        cols[f"theta_b{i}"] = -2.0 * i + 0.2 * rng.normal(size=t.size)
    return Columns(cols)


FIGURES = {"tracking": lambda rec: plots.fig_tracking(rec, "tracking", 3.0),
           "estimates": lambda rec: plots.fig_estimates(rec, 2, "estimates", 3.0),
           "io": lambda rec: plots.fig_io(rec, "input/output")}


def _png(fig, path) -> bytes:
    return save_figure(fig, path, dpi=plots.SAVE_DPI, tight=False, fast_png=True).read_bytes()


def _in_draw(axis) -> bool:
    import inspect

    return any(f.function == "draw" and f.frame.f_locals.get("self") is axis for f in inspect.stack()[1:12])


@pytest.fixture
def sibling_calls(monkeypatch):
    """The axes whose draw ran matplotlib's own ``_get_tick_boxes_siblings`` (the second
    measurement; outside a draw, e.g. in the title's placement, it always runs)."""
    calls = []
    own = Axis._get_tick_boxes_siblings

    def counted(self, renderer):
        if _in_draw(self):
            calls.append(self)
        return own(self, renderer)

    monkeypatch.setattr(Axis, "_get_tick_boxes_siblings", counted)
    return calls


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_a_per_run_figure_is_the_same_file_as_with_matplotlibs_axes(tmp_path, name, sibling_calls):
    fig = FIGURES[name](_columns(1))
    assert all(isinstance(a, _TickBoxesOnce) for ax in fig.axes for a in (ax.xaxis, ax.yaxis))
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert all(isinstance(g, _LegendOnce) for g in legends) and len(legends) == {"io": 0}.get(name, 2)
    assert all(isinstance(b, _LayoutOnce) for g in legends for b in _tree(g._legend_box)
               if type(b).__name__ in ("VPacker", "HPacker", "TextArea"))
    once = _png(fig, tmp_path / "once.png")
    assert sibling_calls == []  # every label placed beside the boxes its draw measured
    plain = _png(_plain(FIGURES[name](_columns(1))), tmp_path / "plain.png")
    assert len(sibling_calls) == 2 * len(fig.axes)  # matplotlib's code measures again, every axis
    assert once == plain


FRAMES = {"tracking": lambda rec, path: plots.frame_tracking(rec, path, "tracking", 3.0),
          "estimates": lambda rec, path: plots.frame_estimates(rec, path, 2, "estimates", 3.0)}


@pytest.mark.parametrize("name", sorted(FRAMES))
def test_a_frame_drawn_with_one_run_then_filled_with_another_is_the_file_drawn_from_scratch(tmp_path, name):
    """What the plot process does: the frame drawn (here: saved) with placeholder data, then
    filled with the run's."""
    frame = FRAMES[name](_columns(2), tmp_path / "f.png")
    _png(frame.fig, tmp_path / "first.png")
    other = _columns(5)
    fig = frame.fill(other)
    assert fig is not None
    assert _png(fig, tmp_path / "again.png") == _png(_plain(FIGURES[name](other)), tmp_path / "plain.png")


def test_labels_aligned_across_axes_are_placed_by_matplotlib(tmp_path, sibling_calls):
    figs = [FIGURES["tracking"](_columns(3)) for _ in range(2)]
    for fig in figs:
        fig.align_ylabels(fig.axes)
    once = _png(figs[0], tmp_path / "once.png")
    assert len(sibling_calls) >= len(figs[0].axes)  # the y labels: matplotlib's own code
    assert once == _png(_plain(figs[1]), tmp_path / "plain.png")


def test_a_legend_lays_out_each_box_once_a_draw(tmp_path, monkeypatch):
    from matplotlib.offsetbox import HPacker, VPacker

    counts: dict = {}
    for cls in (HPacker, VPacker):
        own = cls._get_bbox_and_child_offsets

        def counted(self, renderer, own=own):
            counts[id(self)] = counts.get(id(self), 0) + 1
            return own(self, renderer)

        monkeypatch.setattr(cls, "_get_bbox_and_child_offsets", counted)
    fig = FIGURES["estimates"](_columns(4))
    packers = [b for g in (ax.get_legend() for ax in fig.axes) if g is not None
               for b in _tree(g._legend_box) if isinstance(b, (HPacker, VPacker))]
    _png(fig, tmp_path / "once.png")
    assert len(packers) >= 8 and sorted(counts.get(id(b), 0) for b in packers) == [1] * len(packers)
    counts.clear()
    _png(_plain(fig), tmp_path / "plain.png")
    assert max(counts.get(id(b), 0) for b in packers) >= 3  # matplotlib: once per asking ancestor


def test_a_figure_pickled_and_loaded_is_drawn_the_same(tmp_path):
    import pickle

    fig = FIGURES["tracking"](_columns(6))
    loaded = pickle.loads(pickle.dumps(fig))
    assert isinstance(loaded.axes[0].get_legend(), _LegendOnce)
    assert _png(loaded, tmp_path / "loaded.png") == _png(fig, tmp_path / "fig.png")


def test_a_laid_out_frame_is_saved_with_the_renderer_of_its_layout(tmp_path, monkeypatch):
    """The per-run figures have an Agg canvas of their own: the save draws with the renderer
    (and its cache of text sizes) the layout measured with, it makes none."""
    from matplotlib.backends import backend_agg

    made = []
    own = backend_agg.RendererAgg.__init__

    def counted(self, *args, **kwargs):
        made.append(self)
        own(self, *args, **kwargs)

    monkeypatch.setattr(backend_agg.RendererAgg, "__init__", counted)
    frame = FRAMES["tracking"](_columns(2), tmp_path / "f.png")
    frame.lay_out()
    assert len(made) == 1
    _png(frame.fill(_columns(7)), tmp_path / "f.png")
    assert len(made) == 1


@pytest.mark.parametrize("name", sorted(FRAMES))
def test_a_filled_frame_has_the_pixels_of_the_figure_as_matplotlib_alone_saved_it(tmp_path, name):
    """End to end: the frame path (own canvas, laid out, these classes, encode_rgba) against the
    figure drawn from scratch with matplotlib's classes, a bare canvas and savefig's PNG."""
    import io

    from matplotlib.backend_bases import FigureCanvasBase
    from PIL import Image

    frame = FRAMES[name](_columns(2), tmp_path / "f.png")
    frame.lay_out()
    ours = _png(frame.fill(_columns(8)), tmp_path / "f.png")
    fig = _plain(FIGURES[name](_columns(8)))
    FigureCanvasBase(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=plots.SAVE_DPI, pil_kwargs={"compress_level": 1})
    with Image.open(io.BytesIO(ours)) as a, Image.open(buf) as b:
        assert a.mode == b.mode == "RGBA" and a.info == b.info
        assert np.array_equal(np.asarray(a), np.asarray(b))


def test_importing_the_plots_does_not_import_matplotlib():
    """cosim.plots imports matplotlib (and cosim.draw_once) when it draws, not when imported."""
    import subprocess
    import sys
    from pathlib import Path

    code = "import sys, cosim.plots; assert 'matplotlib' not in sys.modules, sorted(sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[1])
    assert res.returncode == 0, res.stderr[-2000:]


@pytest.mark.parametrize("version", ["3.12.0", "4.0", "3.11.dev0+g123", "unknown"])
def test_a_matplotlib_not_checked_draws_with_its_own_classes(monkeypatch, version):
    import matplotlib

    from cosim import draw_once
    from cosim.plots import _figure

    monkeypatch.setattr(matplotlib, "__version__", version)
    fig = _figure(figsize=(4, 3))
    ax = fig.subplots()
    ax.plot([0, 1], label="a")
    ax.legend()
    draw_once.once_per_draw(fig)
    own = (version.startswith("3.11."))
    assert (type(ax.xaxis) is draw_once._XAxis) == own
    assert (type(ax.get_legend()) is draw_once._LegendOnce) == own
