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

    def plot(self, ax=None):
        """Desired and measured position (Fig. 6-7). Without ``ax``: the full Fig. 6-7 layout
        (position, controller output, pressures) as a new Figure; with ``ax``: the position into
        that Axes. Returns the Figure."""
        from .plots import fig_tracking

        sc, rec = self.scenario, self.recorder
        sw = sc.controller.switch_time if sc.controller.kind != "lead" else None
        if ax is None:
            return fig_tracking(rec, self._title(), sw)
        t = rec.column("t_s")
        ax.plot(t, rec.column("ref_counts"), "k", lw=2.2, label="desired")
        ax.plot(t, rec.column("beta_counts"), "C0", lw=1.0, label="output")
        if sw is not None and sw <= t[-1]:
            ax.axvline(sw, color="0.5", ls="--", lw=0.8)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("beta [counts]")
        ax.set_title(self._title())
        ax.legend(loc="upper right")
        return ax.figure

    def plot_estimates(self):
        """The online estimates a_i, b_i and trace(P) (eq. 16-17) as a new Figure."""
        from .plots import fig_estimates

        sc = self.scenario
        if sc.controller.kind == "lead":
            raise ValueError("a lead-only run has no estimates; plot() shows its tracking")
        return fig_estimates(self.recorder, sc.controller.order, f"{sc.name}: online estimates (eq. 16-17)")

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
