"""The result of a simulated scenario: data, summary, figures, and writing it to a folder.

:func:`cosim.simulate` returns a :class:`Result` without writing anything; :meth:`Result.save`
writes exactly what ``pneumo run`` writes (``results.csv``, ``summary.json``, the figures,
``fmu.log``), and ``pneumo run`` itself writes through :meth:`Result.write_into`.
"""
from __future__ import annotations

from pathlib import Path

from common.atomic import atomic_write_json, atomic_write_text


class Result:
    """One run of a scenario (from :func:`cosim.simulate`).

    Attributes
    ----------
    scenario : Scenario
    status : str
        ``"ok"``, ``"fault"`` or ``"interrupted"``.
    message : str
        What ended a faulted run.
    recorder : Recorder
        The recorded samples (see :meth:`to_dataframe`).
    run : RunResult
        Everything the master returned.
    """

    def __init__(self, run, profile: bool = False):
        self.run = run
        self.scenario = run.scenario
        self.status = run.status
        self.message = run.message
        self.recorder = run.recorder
        self._profile = profile
        self._summary = None

    def __repr__(self) -> str:
        s = self.summary
        return (f"<Result {self.scenario.name}: {self.status}, verdict {s.get('verdict')}, RMS after switch "
                f"{s.get('rms_error_after_counts')} counts>")

    @property
    def summary(self) -> dict:
        """The content of ``summary.json`` (settings, RMS errors, verdict, theta, timing ...)."""
        if self._summary is None:
            from .summary import compute_summary

            s = compute_summary(self.run)
            if self._profile:
                s["profile"] = self.run.profile
            self._summary = s
        return self._summary

    def to_dataframe(self):
        """The samples as a pandas DataFrame: the columns and units (``df.attrs["units"]``) of
        ``results.csv``."""
        return self.recorder.to_dataframe()

    # -- figures ---------------------------------------------------------------------------------
    def _title(self) -> str:
        sc = self.scenario
        return f"{sc.name}: nominal beta = {sc.reference.nominal:g} counts"

    def _switch_time(self):
        sc = self.scenario
        return sc.controller.switch_time if sc.controller.kind != "lead" else None

    def plot(self, ax=None, show: bool = False):
        """Desired and measured position, controller output and pressures (the Fig. 6-7 layout),
        the switch to adaptive control marked.

        Parameters
        ----------
        ax : matplotlib Axes or sequence of 3 Axes, optional
            Draw into these instead of a new Figure: one Axes gets the position panel, three Axes
            (e.g. ``fig.subplots(3, 1, sharex=True)``) get position, controller output [V] and
            pressure difference [bar].
        show : bool
            Put the figure on screen (``matplotlib.pyplot.show()``, blocks until it is closed);
            for a script. In Jupyter the returned Figure is shown inline when it is the cell's
            value (or through ``display(fig)``), no ``%matplotlib`` needed.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from .plots import fig_tracking

        _enable_inline_display()
        fig = fig_tracking(self.recorder, self._title(), self._switch_time(), axes=ax, pyplot=show and ax is None)
        if show:
            _show()
        return fig

    def plot_estimates(self, ax=None, show: bool = False):
        """The online estimates a_i, b_i [counts/V] and trace(P) (eq. 16-17), the switch marked.

        Parameters
        ----------
        ax : sequence of 3 matplotlib Axes, optional
            Draw a_i, b_i and trace(P) into these instead of a new Figure.
        show : bool
            Put the figure on screen, as in :meth:`plot`.

        Returns
        -------
        matplotlib.figure.Figure

        Raises
        ------
        ValueError
            For a lead-only run, which has no estimates.
        """
        from .plots import fig_estimates

        sc = self.scenario
        if sc.controller.kind == "lead":
            raise ValueError("a lead-only run has no estimates; plot() shows its tracking")
        _enable_inline_display()
        fig = fig_estimates(self.recorder, sc.controller.order, f"{sc.name}: online estimates (eq. 16-17)",
                            self._switch_time(), axes=ax, pyplot=show and ax is None)
        if show:
            _show()
        return fig

    # -- writing ---------------------------------------------------------------------------------
    def write_into(self, folder: Path, plots: bool | None = None, fmu_log: bool = True) -> dict:
        """Write results.csv, summary.json, the figures (and fmu.log) into the existing ``folder``
        in that order, so that a failing plot never loses the results; returns the summary."""
        from .runner import write_plots

        folder = Path(folder)
        self.recorder.write_csv(folder / "results.csv")
        summary = self.summary
        atomic_write_json(folder / "summary.json", summary)
        if fmu_log and self.run.fmu_log is not None:
            atomic_write_text(folder / "fmu.log", "".join(f"{ln}\n" for ln in self.run.fmu_log))
        if self.status != "interrupted" and (plots if plots is not None else self.scenario.outputs.plots):
            summary["plots"] = write_plots(self.run, folder)
            atomic_write_json(folder / "summary.json", summary)
        return summary

    def save(self, out_dir, plots: bool | None = None) -> Path:
        """Write what ``pneumo run`` writes into ``out_dir`` (replacing an earlier run there as a
        whole); returns the folder."""
        from common.atomic import new_work_dir, replace_dir

        from .runner import check_run_dir

        from .outdir import mark

        out = check_run_dir(out_dir)
        work = new_work_dir(out)
        try:
            mark(work)
            self.write_into(work, plots)
        except BaseException:
            import shutil

            shutil.rmtree(work, ignore_errors=True)
            raise
        replace_dir(work, out)
        return out


def _show() -> None:
    import matplotlib.pyplot as plt

    plt.show()


def _figure_png(fig) -> bytes:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def _enable_inline_display() -> None:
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
