"""The result of a simulated scenario: its data and summary, with thin methods for figures and files.

:func:`cosim.simulate` returns a :class:`Result` without writing anything; :meth:`Result.save`
writes exactly what ``pneumo run`` writes (``results.csv``, ``summary.json``, the figures,
``fmu.log``), and ``pneumo run`` itself writes through :meth:`Result.write_into`. The figures are
drawn by :mod:`cosim.plots`, the files written by :mod:`cosim.result_files`: this module imports
neither the runner nor the writers at import time.
"""
from __future__ import annotations

from pathlib import Path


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
        from .plots import enable_inline_display, fig_tracking, show_figures

        enable_inline_display()
        fig = fig_tracking(self.recorder, self._title(), self._switch_time(), axes=ax, pyplot=show and ax is None)
        if show:
            show_figures()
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
        from .plots import enable_inline_display, fig_estimates, show_figures

        sc = self.scenario
        if sc.controller.kind == "lead":
            raise ValueError("a lead-only run has no estimates; plot() shows its tracking")
        enable_inline_display()
        fig = fig_estimates(self.recorder, sc.controller.order, f"{sc.name}: online estimates (eq. 16-17)",
                            self._switch_time(), axes=ax, pyplot=show and ax is None)
        if show:
            show_figures()
        return fig

    # -- writing ---------------------------------------------------------------------------------
    def write_into(self, folder: Path, plots: bool | None = None, fmu_log: bool = True) -> dict:
        """Write results.csv, summary.json, the figures (and fmu.log) into the existing ``folder``
        (:func:`cosim.result_files.write_into`); returns the summary."""
        from .result_files import write_into

        return write_into(self, folder, plots, fmu_log)

    def save(self, out_dir, plots: bool | None = None) -> Path:
        """Write what ``pneumo run`` writes into ``out_dir`` (replacing an earlier run there as a
        whole); returns the folder (:func:`cosim.result_files.save`)."""
        from .result_files import save

        return save(self, out_dir, plots)
