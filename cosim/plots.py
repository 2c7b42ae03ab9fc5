"""Figures laid out like the paper's (Fig. 3-7), written atomically as PNG.

The figures are built on :class:`matplotlib.figure.Figure` directly, without pyplot: no backend is
selected (a notebook keeps its inline backend), nothing global is touched, and pyplot's import
(~0.3 s of every run) is saved. ``fig_*`` return the Figure (drawn into ``axes`` when given; with
``pyplot=True`` a pyplot-managed figure that ``pyplot.show()`` puts on screen); ``plot_*`` write
it to a file. The per-run figures (tracking, input/output, estimates) are each defined once, as
the series of their lines (``_*_series``: what the data decide) and the figure drawn from them
(``_tracking``, ``_io``, ``_estimates``); ``frame_*`` build the same figure from placeholder data
before the run has its own (:class:`Frame`, what the plot process of ``pneumo run`` does while
the command simulates), and ``plot_*(..., frame=)`` fill it with the data.
"""
from __future__ import annotations

import re

import numpy as np

from common.atomic import save_figure


def _figure(margins: dict | None = None, pyplot: bool = False, **kw):
    """A bare Figure (or, with ``pyplot``, one managed by pyplot so that it can be shown on screen);
    with ``margins`` (subplot parameters in figure fractions) it is laid out once, here, and saved
    without the second draw that ``bbox_inches="tight"`` costs.

    A bare Figure gets an Agg canvas of its own (no backend chosen: nothing global changes), so
    that every measurement and draw of the figure at one dpi uses one renderer, and with it one
    cache of text sizes: without it matplotlib makes a renderer per measurement
    (``Figure._get_renderer``) and per save, and measures every text again for each; a frame's
    texts measured ahead of its data (:meth:`Frame.layout_steps`) are then measured once (paper-fig7's
    figures after their data, CPU: tracking 0.095 -> 0.083 s, estimates 0.071 -> 0.064 s,
    bench/bench_figure.py)."""
    if pyplot:
        import matplotlib.pyplot as plt

        fig = plt.figure(**kw)
    else:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(**kw)
        FigureCanvasAgg(fig)
    if margins is not None:
        fig.subplots_adjust(**margins)  # Figure(subplotpars=...) is reset by the rc defaults
    return fig


def _once_per_draw(fig):
    """:func:`cosim.draw_once.once_per_draw` (imported here: it imports matplotlib's artists)."""
    from .draw_once import once_per_draw

    return once_per_draw(fig)


_SUPERSCRIPT = str.maketrans("0123456789-", "\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079\u207b")
_MINUS, _TIMES = "\u2212", "\u00d7"
_POWER = re.compile(r"\$\\mathdefault\{(-?)(?:([0-9.]+)\\times)?([0-9]+)\^\{(-?[0-9]+)\}\}\$")


def _plain_log_labels(ax) -> None:
    """The labels of ``ax``'s log y axis as matplotlib writes them
    (:class:`~matplotlib.ticker.LogFormatterSciNotation`: which ticks get a label, 10^n, 2x10^n),
    with Unicode superscripts instead of mathtext: the same labels, without the set-up of the
    mathtext parser and its fonts (a tenth of a run's figure time)."""
    from matplotlib.ticker import LogFormatterSciNotation

    class PlainLogFormatter(LogFormatterSciNotation):
        def __call__(self, x, pos=None):
            s = super().__call__(x, pos)
            m = _POWER.fullmatch(s)
            if m is None:
                return s  # another form (a plain number in mathtext): as matplotlib draws it
            sign, coeff, base, exp = m.groups()
            return (_MINUS if sign else "") + (coeff + _TIMES if coeff else "") + base + exp.translate(_SUPERSCRIPT)

    # the formatters matplotlib's log scale sets (base 10; the minor ticks labelled when few decades show)
    ax.yaxis.set_major_formatter(PlainLogFormatter(10.0))
    ax.yaxis.set_minor_formatter(PlainLogFormatter(10.0, labelOnlyBase=False))


def _few_time_ticks(ax) -> None:
    """At most 5 intervals on the (shared) time axis of a new per-run figure (0, 5, ... 20 s for
    a 20 s run instead of every 2.5 s): every tick of every panel is an object matplotlib builds
    and lays out, the bulk of a figure's drawing time."""
    ax.locator_params(axis="x", nbins=5)


def _axes_list(axes, n: int, what: str) -> list:
    """``axes`` (one Axes or a sequence of them) as a list of 1 or ``n`` Axes."""
    seq = list(np.ravel(np.asarray(axes, dtype=object))) if not hasattr(axes, "plot") else [axes]
    if len(seq) not in (1, n) or not all(hasattr(a, "plot") for a in seq):
        raise ValueError(f"ax: give one Axes (the {what} panel) or a sequence of {n} Axes (every panel), "
                         f"not {len(seq)} objects")
    return seq


#: the resolution of the per-run figures' PNG files (dots per inch)
SAVE_DPI = 120

# fixed margins of the per-run figures (8 in wide): room for the tick labels and axis labels
_RUN_MARGINS = {"left": 0.1, "right": 0.97, "bottom": 0.07, "top": 0.95, "hspace": 0.12}


def _switch_shown(switch_time: float | None, t_end: float) -> bool:
    """Whether :func:`mark_switch` draws the switch line of a run ending at ``t_end``."""
    return switch_time is not None and switch_time <= t_end


def mark_switch(ax, switch_time: float | None, t_end: float, label: bool = True) -> None:
    """The switch to adaptive control as a dashed vertical line (labelled in the legend)."""
    if _switch_shown(switch_time, t_end):
        ax.axvline(switch_time, color="0.35", ls="--", lw=0.9,
                   label=f"adaptation on ({switch_time:g} s)" if label else None)


class Frame:
    """A per-run figure built before its data (:func:`frame_tracking`, :func:`frame_estimates`,
    :func:`frame_io`): the Figure with every artist of the figure, its lines holding placeholder
    data (:class:`cosim.figure_jobs.Expected`). :meth:`fill` gives the lines the recorded data; the
    figure saved is then the same byte for byte as the one drawn from scratch with that data
    (tests/test_plot_frames.py). What the plot process (cosim/plot_child.py) builds, and lays
    out (:meth:`layout_steps`), while the command still simulates."""

    def __init__(self, fig, lines: list, series, shape, built_for):
        self.fig = fig
        self._lines = lines
        self._series = series        # rec -> the (x, y) of each line, in the order of ``lines``
        self._shape = shape          # series -> what else the data decide (whether the switch line shows)
        self._built_for = built_for  # the shape of the placeholder series the frame was built with

    def layout_steps(self) -> list:
        """The frame laid out ahead of its data at the PNG's dpi (:data:`SAVE_DPI`), in steps (each
        a callable) between which the plot process looks for the data: what a draw makes first and
        the data do not change, each Axes' tight bounding box (``Axes.get_tightbbox``) in three
        pieces: its x axis (its ticks made, their labels measured), its y axis, then the rest (the
        titles placed and measured, the legend, the spines), all measured with one renderer.
        Measured on paper-fig7's figures (CPU, after the data): tracking 0.155 s from a built
        frame, 0.130 s after its layout (0.070 s), the same as after a whole draw without
        rendering; estimates 0.142 -> 0.115 s. The two frames' layout: 18 steps of at most 9-12 ms,
        107-121 ms in all, where one whole ``get_tightbbox`` per Axes (a renderer each) was 6 steps
        of up to 23-24 ms, 118-126 ms: data that arrive during the layout wait 3.4-3.9 ms for the
        step to end on average, not 10-11 ms; the draws after either layout take the same time
        (200-220 ms for both figures). An Axes placed by a locator, or a matplotlib without
        ``Axes._update_title_position``, is laid out in one step. Stopped after any step, the frame
        gives the same file (tests/test_plot_frames.py)."""
        fig = self.fig
        fig.set_dpi(SAVE_DPI)
        # every step measures with the renderer of the figure's own Agg canvas (:func:`_figure`),
        # which the canvas keeps while size and dpi stay: the one the save draws with
        renderer = fig._get_renderer

        def x_axis(ax):
            ax.apply_aspect()  # first, as in get_tightbbox (an Axes without a locator)
            if ax.axison and ax.xaxis.get_visible():
                ax.xaxis.get_tightbbox(renderer())

        def y_axis(ax):
            if ax.axison and ax.yaxis.get_visible():
                ax.yaxis.get_tightbbox(renderer())

        def rest(ax):
            # get_tightbbox after its axes (matplotlib 3.11's order): the titles placed, then
            # measured, then every other artist that counts for the bounding box
            r = renderer()
            ax._update_title_position(r)
            for title in (ax.title, ax._left_title, ax._right_title):
                if title.get_visible():
                    title.get_window_extent(r)
            for artist in ax.get_default_bbox_extra_artists():
                artist.get_tightbbox(r)

        steps: list = []
        for ax in fig.axes:
            if not ax.get_visible():
                continue
            if ax.get_axes_locator() is not None or not callable(getattr(ax, "_update_title_position", None)):
                steps.append(lambda ax=ax: ax.get_tightbbox(renderer()))
            else:
                steps += [lambda ax=ax: x_axis(ax), lambda ax=ax: y_axis(ax), lambda ax=ax: rest(ax)]
        return steps

    def lay_out(self) -> None:
        """Every step of :meth:`layout_steps` at once."""
        for step in self.layout_steps():
            step()

    def fill(self, rec):
        """The Figure with ``rec``'s data in its lines, autoscaled; None when the data need another
        figure than the frame (the run ended before the switch time: no switch line, another
        legend): draw that one from scratch."""
        data = self._series(rec)
        if len(data) != len(self._lines) or self._shape(data) != self._built_for:
            return None
        for line, (x, y) in zip(self._lines, data):
            line.set_data(x, y)
        axes = self.fig.axes
        for ax in axes:  # every data limit first: the shared time axis is scaled over all panels
            ax.relim()
        for ax in axes:
            ax.autoscale_view()
        return self.fig


def _tracking_series(rec, panels: int = 3) -> list:
    """The (x, y) of each line of :func:`fig_tracking`, in the order they are drawn."""
    t = rec.column("t_s")
    out = [(t, rec.column("ref_counts")), (t, rec.column("beta_counts"))]
    if panels > 1:
        out += [(t, rec.column("u_dac_V")), (t, rec.column("dp_Pa") / 1e5), (t, rec.column("dp_cmd_Pa") / 1e5)]
    return out


def _tracking(series: list, title: str, switch_time: float | None, axes=None, pyplot: bool = False):
    """:func:`fig_tracking` drawn from its ``series`` (:func:`_tracking_series`): (Figure, lines)."""
    t_end = series[0][0][-1]
    if axes is None:
        fig = _figure(_RUN_MARGINS, pyplot=pyplot, figsize=(8, 8))
        axes = list(fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1, 1]}))
        _few_time_ticks(axes[-1])
    else:
        fig = None
        axes = _axes_list(axes, 3, "position")
    ax = axes[0]
    lines = [*ax.plot(*series[0], "k", lw=2.2, label="desired"), *ax.plot(*series[1], "C0", lw=1.0, label="output")]
    mark_switch(ax, switch_time, t_end)
    ax.set_ylabel("beta [counts]")
    ax.set_title(title, y=1.0)
    ax.legend(loc="upper right")
    ax.grid(True, alpha=0.4)
    if len(axes) == 1:
        ax.set_xlabel("time [s]")
        return ax.figure, lines
    lines += axes[1].plot(*series[2], "C1", lw=0.8)
    axes[1].set_ylabel("u [V]")
    lines += axes[2].plot(*series[3], "C2", lw=0.8, label="p_a - p_b")
    lines += axes[2].plot(*series[4], "C3", lw=0.6, alpha=0.7, label="command")
    axes[2].set_ylabel("dp [bar]")
    axes[2].set_xlabel("time [s]")
    axes[2].legend(loc="upper right")
    for a in axes[1:]:
        a.grid(True, alpha=0.4)
        mark_switch(a, switch_time, t_end, label=False)
    if fig is not None:
        _once_per_draw(fig)
    return axes[0].figure, lines


def _switch_shape(switch_time: float | None):
    return lambda series: _switch_shown(switch_time, series[0][0][-1])


def fig_tracking(rec, title: str, switch_time: float | None = None, axes=None, pyplot: bool = False):
    """Fig. 6/7 layout: desired position (bold) and output; below, controller output and pressures.

    ``axes``: one Axes (the position panel only) or a sequence of three (position, controller
    output, pressures) to draw into; default: a new Figure. Returns the Figure."""
    panels = 3 if axes is None else len(_axes_list(axes, 3, "position"))
    return _tracking(_tracking_series(rec, panels), title, switch_time, axes, pyplot)[0]


def frame_tracking(rec, path, title: str, switch_time: float | None = None) -> Frame:
    """The :class:`Frame` of :func:`plot_tracking` (same arguments; ``rec`` placeholder columns)."""
    series = _tracking_series(rec)
    fig, lines = _tracking(series, title, switch_time)
    shape = _switch_shape(switch_time)
    return Frame(fig, lines, _tracking_series, shape, shape(series))


def _save(fig, path) -> None:
    save_figure(fig, path, dpi=SAVE_DPI, tight=False, fast_png=True)


def _filled(frame: Frame | None, rec, draw):
    """``frame`` filled with ``rec``'s data, or (no frame, or data it does not fit) ``draw()``."""
    fig = frame.fill(rec) if frame is not None else None
    return draw() if fig is None else fig


def plot_tracking(rec, path, title: str, switch_time: float | None = None, frame: Frame | None = None) -> None:
    """:func:`fig_tracking` written to ``path``; ``frame``: its :func:`frame_tracking`, used when
    the data fit it."""
    _save(_filled(frame, rec, lambda: fig_tracking(rec, title, switch_time)), path)


def _io_series(rec, n_samples: int | None = None) -> list:
    """The (x, y) of the two lines of :func:`fig_io`."""
    u = rec.column("u_ctrl_V")
    y = rec.column("beta_counts")
    k = np.arange(len(u))
    if n_samples:
        u, y, k = u[:n_samples], y[:n_samples], k[:n_samples]
    return [(k, u), (k, y)]


def _io(series: list, title: str):
    fig = _figure(dict(_RUN_MARGINS, bottom=0.1, top=0.93), figsize=(8, 5))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    lines = a1.plot(*series[0], "k", lw=0.8)
    a1.set_ylabel("input u [V]")
    a1.set_title(title)
    lines += a2.plot(*series[1], "k", lw=0.8)
    a2.set_ylabel("output [counts]")
    a2.set_xlabel("time step")
    for a in (a1, a2):
        a.grid(True, alpha=0.4)
    return _once_per_draw(fig), lines


def fig_io(rec, title: str, n_samples: int | None = None):
    """Fig. 3 layout: input (compensator output, upper) and output (lower) against time step."""
    return _io(_io_series(rec, n_samples), title)[0]


def frame_io(rec, path, title: str, n_samples: int | None = None) -> Frame:
    """The :class:`Frame` of :func:`plot_io` (same arguments; ``rec`` placeholder columns)."""
    fig, lines = _io(_io_series(rec, n_samples), title)
    return Frame(fig, lines, lambda r: _io_series(r, n_samples), lambda series: None, None)


def plot_io(rec, path, title: str, n_samples: int | None = None, frame: Frame | None = None) -> None:
    """:func:`fig_io` written to ``path``; ``frame``: its :func:`frame_io`, used when the data fit it."""
    _save(_filled(frame, rec, lambda: fig_io(rec, title, n_samples)), path)


def _estimates_series(rec, order: int) -> list:
    """The (x, y) of each line of :func:`fig_estimates`, in the order they are drawn."""
    t = rec.column("t_s")
    out = []
    for i in range(order):
        out += [(t, rec.column(f"theta_a{i+1}")), (t, rec.column(f"theta_b{i+1}"))]
    return out + [(t, np.abs(rec.column("P_trace")) + 1e-300)]


def _estimates(series: list, order: int, title: str, switch_time: float | None, axes=None, pyplot: bool = False):
    """:func:`fig_estimates` drawn from its ``series`` (:func:`_estimates_series`): (Figure, lines)."""
    t_end = series[0][0][-1]
    if axes is None:
        fig = _figure(dict(_RUN_MARGINS, left=0.11, bottom=0.08), pyplot=pyplot, figsize=(8, 7))
        axes = list(fig.subplots(3, 1, sharex=True))
        _few_time_ticks(axes[-1])
    else:
        fig = None
        axes = _axes_list(axes, 3, "")
        if len(axes) != 3:
            raise ValueError("ax: give a sequence of 3 Axes (a_i, b_i, trace P)")
    lines = []
    for i in range(order):
        lines += axes[0].plot(*series[2 * i], label=f"a{i+1}")
        lines += axes[1].plot(*series[2 * i + 1], label=f"b{i+1}")
    lines += axes[2].semilogy(*series[-1])
    _plain_log_labels(axes[2])
    if fig is not None:
        # the decades alone: the eight minor ticks a decade cost a tenth of the figure's time
        from matplotlib.ticker import NullLocator

        axes[2].yaxis.set_minor_locator(NullLocator())
    for k, a in enumerate(axes):
        mark_switch(a, switch_time, t_end, label=k == 0)
    axes[0].set_title(title, y=1.0)
    axes[0].set_ylabel("a_i")
    axes[1].set_ylabel("b_i [counts/V]")
    axes[2].set_ylabel("trace P")
    axes[2].set_xlabel("time [s]")
    axes[0].legend(loc="upper right", ncol=order + 1)
    axes[1].legend(loc="upper right", ncol=order)
    for a in axes:
        a.grid(True, alpha=0.4)
    if fig is not None:
        _once_per_draw(fig)
    return axes[0].figure, lines


def fig_estimates(rec, order: int, title: str, switch_time: float | None = None, axes=None,
                  pyplot: bool = False):
    """Online estimates a_i, b_i and the covariance trace (eq. 16-17) against time, the switch to
    adaptive control marked. ``axes``: a sequence of three Axes to draw into; default: a new Figure."""
    return _estimates(_estimates_series(rec, order), order, title, switch_time, axes, pyplot)[0]


def frame_estimates(rec, path, order: int, title: str, switch_time: float | None = None) -> Frame:
    """The :class:`Frame` of :func:`plot_estimates` (same arguments; ``rec`` placeholder columns)."""
    series = _estimates_series(rec, order)
    fig, lines = _estimates(series, order, title, switch_time)
    shape = _switch_shape(switch_time)
    return Frame(fig, lines, lambda r: _estimates_series(r, order), shape, shape(series))


def plot_estimates(rec, path, order: int, title: str, switch_time: float | None = None,
                   frame: Frame | None = None) -> None:
    """:func:`fig_estimates` written to ``path``; ``frame``: its :func:`frame_estimates`, used when
    the data fit it."""
    _save(_filled(frame, rec, lambda: fig_estimates(rec, order, title, switch_time)), path)


#: the frame of each per-run figure, by the name of the function that writes it
FRAMES = {"plot_tracking": frame_tracking, "plot_io": frame_io, "plot_estimates": frame_estimates}


def fig_lattice_compare(curves: dict, title: str):
    """Fig. 5 layout: J_N (eq. 15, counts^2) against model order, one panel per nominal position;
    ``title`` is the figure's title, each panel is labelled with its position."""
    n = len(curves)
    fig = _figure(figsize=(5.5, 0.6 + 3.0 * n), layout="constrained")
    axes = fig.subplots(n, 1, squeeze=False, sharex=True)
    fig.suptitle(title)
    for ax, (label, J) in zip(axes[:, 0], curves.items()):
        orders = sorted(int(k) for k in J)
        ax.plot(orders, [J[str(m)] if str(m) in J else J[m] for m in orders], "ko-")
        ax.set_yscale("log")
        _plain_log_labels(ax)
        ax.set_ylabel("J_N [counts^2]")
        ax.set_title(label, fontsize="medium")
        ax.set_xticks(orders)
        ax.grid(True, alpha=0.4)
    axes[-1, 0].set_xlabel("model order")
    return fig


def plot_lattice_compare(curves: dict, path, title: str) -> None:
    """:func:`fig_lattice_compare` written to ``path``."""
    save_figure(fig_lattice_compare(curves, title), path, fast_png=True)


def fig_recovery(results: dict, event_times, title: str, window_s: float = 2.0):
    """Tracking error of each run (``{label: results.csv}``) through the events: |e| and its
    moving RMS over the trailing ``window_s`` (:func:`cosim.recovery.trailing_rms`: the value at t
    from the samples up to t only); the events as vertical lines."""
    import pandas as pd

    from .recovery import trailing_rms

    fig = _figure(figsize=(8, 5))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    for i, (label, path) in enumerate(results.items()):
        df = pd.read_csv(path)
        t = df["t_s"].to_numpy()
        e = df["beta_counts"].to_numpy() - df["ref_counts"].to_numpy()
        a1.plot(t, e, color=f"C{i}", lw=0.7, label=label)
        n = max(1, int(round(window_s / max(t[1] - t[0], 1e-12)))) if len(t) > 1 else 1
        rms = trailing_rms(e, n)   # causal: no look-ahead before an event, no zero padding at the end
        a2.plot(t, rms, color=f"C{i}", lw=1.2, label=label)
    for a in (a1, a2):
        for te in event_times:
            a.axvline(te, color="k", ls="--", lw=0.9)
        a.grid(True, alpha=0.4)
    a1.set_ylabel("y - y_d [counts]")
    a1.set_title(title)
    a1.legend(loc="upper right")
    a2.set_ylabel(f"RMS over the last {window_s:g} s [counts]")
    a2.set_xlabel("time [s]")
    return fig


def plot_recovery(results: dict, event_times, path, title: str) -> None:
    """:func:`fig_recovery` written to ``path``."""
    save_figure(fig_recovery(results, event_times, title), path, fast_png=True)


def show_figures() -> None:
    """Put the figures on screen (``matplotlib.pyplot.show()``, blocks until they are closed)."""
    import matplotlib.pyplot as plt

    plt.show()


def _figure_png(fig) -> bytes:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def enable_inline_display() -> None:
    """In IPython/Jupyter, let a bare :class:`matplotlib.figure.Figure` display as PNG.

    Our figures are not made through pyplot (no backend is chosen, nothing global kept), so the
    inline backend, which registers a PNG formatter for Figures only once pyplot is set up for it,
    would show ``<Figure size ...>``; registering the formatter here needs no ``%matplotlib``.
    A formatter already registered (matplotlib-inline's) is kept."""
    import sys

    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython is not None else None
    if shell is None or not hasattr(shell, "display_formatter"):
        return
    from matplotlib.figure import Figure

    png = shell.display_formatter.formatters.get("image/png")
    if png is None:
        return
    try:
        png.lookup_by_type(Figure)
    except KeyError:
        png.for_type(Figure, _figure_png)
