"""The result of a simulated scenario: its data and summary, with thin methods for figures and files.

:func:`cosim.simulate` returns a :class:`Result` without writing anything; :meth:`Result.save`
writes exactly what ``pneumo run`` writes (``results.csv``, ``summary.json``, the figures,
``fmu.log``), and ``pneumo run`` itself writes through :meth:`Result.write_into`. The figures are
drawn by :mod:`cosim.plots`, the files written by :mod:`cosim.result_files`: this module imports
neither the runner nor the writers at import time.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TypedDict

if TYPE_CHECKING:  # annotations only: the scenario and recorder modules stay unimported here
    from .recorder import Recorder
    from .scenario import Scenario
    from .summary import Summary

RunStatus = Literal["ok", "fault", "interrupted"]


class Profile(TypedDict, total=False):
    """Wall-clock time of a profiled run [s] (``summary.json["profile"]``)."""

    plant_s: float
    controller_s: float
    total_s: float
    other_s: float


class LeadDesign(TypedDict):
    """The lead compensator ``K (1 - z0 q^-1) / (1 - p0 q^-1)`` (eq. 12 with n = 1)."""

    K: float     # [V/count]
    z0: float
    p0: float


class Arma(TypedDict):
    """ARMA coefficients of eq. 13: ``a`` [1], ``b`` [counts/V]."""

    a: list[float]
    b: list[float]


class Design(TypedDict, total=False):
    """What the set-up designed (``summary.json["design"]``): the trim and the lead's design."""

    trim_u_V: float
    trim_dp_Pa: float
    J_hat: float             # design model [V s^2/count]
    tau: float               # design model [s]
    lead: LeadDesign
    reduced_arma: Arma       # eq. 18


class PlantInfo(TypedDict, total=False):
    """What the plant is (``summary.json["plant"]``), for an FMU plant with its interface."""

    kind: str
    fmi_version: str
    interface: str
    model_identifier: str
    model_name: str
    path: str
    me_stats: dict[str, Any]  # Model Exchange integrator counters


class AppliedEvent(TypedDict):
    """A timed event as applied (``summary.json["events"]``)."""

    time: float          # as given [s]
    applied_at_s: float  # the controller instant it took effect at [s]
    set: dict[str, Any]


class Offline(TypedDict, total=False):
    """Offline identification over the run's own data (Fig. 4, Fig. 5; ``summary.json["offline"]``)."""

    identify: dict[str, Any]            # order, theta_a, theta_b (and the in-memory "_result")
    lattice_J: dict[str, float]         # J_N by order N (eq. 15)
    lattice_theta: dict[str, list[float]]
    lattice_equations: Any
    lattice_step: int
    lattice_window: Any
    error: str                          # why the analysis failed


@dataclass(frozen=True)
class RunResult:
    """Everything the master returns for one run (:meth:`cosim.master.Master.run`).

    Frozen: a later step (the offline analysis, the isolation's recorder) makes a new one with
    :meth:`replace`.

    Attributes
    ----------
    scenario : Scenario
    recorder : Recorder
        The recorded samples.
    status : {"ok", "fault", "interrupted"}
    message : str
        What ended a faulted or interrupted run.
    fault_time : float or None
        When it ended [s].
    wall_time, sim_time : float
        Wall-clock time of the run and simulated time [s].
    profile : Profile
        Time spent in the plant and the controller [s] (empty unless profiled).
    controller_status : dict
        The controller's counters (``n_fallbacks`` ...).
    design : Design
    warnings : list of str
    offline : Offline
    plant_info : PlantInfo
    events : list of AppliedEvent
    fmu_log : list of str or None
        The plant FMU's newest log lines (all of them go to ``fmu.log``).
    """

    scenario: Scenario
    recorder: Recorder
    status: RunStatus
    message: str = ""
    fault_time: float | None = None
    wall_time: float = 0.0
    sim_time: float = 0.0
    profile: Profile = field(default_factory=lambda: Profile())
    controller_status: dict[str, Any] = field(default_factory=dict)
    design: Design = field(default_factory=lambda: Design())
    warnings: list[str] = field(default_factory=list)
    offline: Offline = field(default_factory=lambda: Offline())
    plant_info: PlantInfo = field(default_factory=lambda: PlantInfo())
    events: list[AppliedEvent] = field(default_factory=list)
    fmu_log: list[str] | None = None

    def replace(self, **changes: Any) -> RunResult:
        """A copy with ``changes`` (field name -> value), e.g. ``run.replace(offline=...)``."""
        return dataclasses.replace(self, **changes)

    def completed(self) -> RunResult:
        """This run with the columns its recorder left for later filled
        (:meth:`cosim.master.Master.run`'s ``radii_later``), their time counted in ``wall_time``
        (and a profile's ``total_s``, ``other_s``) as when the run fills them itself; ``self``
        when nothing was left."""
        if not self.recorder.pending:
            return self
        t0 = time.perf_counter()
        self.recorder.complete()
        dt = time.perf_counter() - t0
        prof = Profile(**self.profile)
        if "total_s" in prof:  # a profiled run's (Master.run: both or neither)
            prof["total_s"] += dt
            prof["other_s"] = prof.get("other_s", 0.0) + dt
        return self.replace(wall_time=self.wall_time + dt, profile=prof)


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

    def __init__(self, run: RunResult, profile: bool = False):
        self.run = run
        self.scenario = run.scenario
        self.status = run.status
        self.message = run.message
        self.recorder = run.recorder
        self._profile = profile
        self._summary: Summary | None = None   # computed on first use

    def __repr__(self) -> str:
        s = self.summary
        return (f"<Result {self.scenario.name}: {self.status}, verdict {s.get('verdict')}, RMS after switch "
                f"{s.get('rms_error_after_counts')} counts>")

    @property
    def summary(self) -> Summary:
        """The content of ``summary.json`` (settings, RMS errors, verdict, theta, timing ...)."""
        s = self._summary
        if s is None:
            from .summary import compute_summary

            s = compute_summary(self.run)
            if self._profile:
                s["profile"] = self.run.profile
            self._summary = s
        return s

    def to_dataframe(self):
        """The recorded samples.

        Returns
        -------
        pandas.DataFrame
            The columns of ``results.csv`` (names end in their unit: ``t_s``, ``beta_counts``,
            ``u_ctrl_V``, ``p_a_Pa`` ...); ``df.attrs["units"]`` and ``df.attrs["descriptions"]``
            map each column to its unit and meaning.
        """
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
    def write_into(self, folder: Path, plots: bool | None = None, fmu_log: bool = True) -> Summary:
        """Write results.csv, summary.json, the figures (and fmu.log) into the existing ``folder``
        (:func:`cosim.result_files.write_into`), each file atomically.

        Parameters
        ----------
        folder : path
            An existing folder; files of the same names in it are replaced.
        plots : bool, optional
            Draw the figures; default the scenario's ``outputs.plots``.
        fmu_log : bool
            Write the FMU's log lines kept in memory to ``fmu.log``.

        Returns
        -------
        Summary
            What ``summary.json`` holds (with ``plots``: the figures' file names).
        """
        from .result_files import write_into

        return write_into(self, folder, plots, fmu_log)

    def save(self, out_dir, plots: bool | None = None) -> Path:
        """Write what ``pneumo run`` writes into ``out_dir``, replacing an earlier run there as a
        whole (:func:`cosim.result_files.save`).

        Parameters
        ----------
        out_dir : str or path
            The run's folder: created, or replaced when it is empty or an earlier run's.
        plots : bool, optional
            Draw the figures; default the scenario's ``outputs.plots``.

        Returns
        -------
        pathlib.Path
            The folder written.

        Raises
        ------
        ValueError
            ``out_dir`` is a file, or a folder that holds something other than a run.
        """
        from .result_files import save

        return save(self, out_dir, plots)
