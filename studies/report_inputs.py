"""What the reproduction report (:mod:`studies.report`) reads: the runs of the built-in scenarios
and the results of its studies, typed.

A run is its ``summary.json`` (:class:`cosim.summary.Summary`) and its folder (``results.csv``,
read as a :class:`Series`); the studies' results are :class:`ReportJobs`.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypedDict, cast

import numpy as np

from cosim.summary import LatticeSummary, Summary


class Series(TypedDict):
    """The columns of a run's ``results.csv`` the report uses, one value per recorded sample."""

    t: np.ndarray   # time [s]
    e: np.ndarray   # beta - y_d [counts]
    u: np.ndarray   # controller output [V]
    y: np.ndarray   # beta [counts]
    r: np.ndarray   # y_d [counts]


def read_series(folder: str | Path) -> Series:
    """The :class:`Series` of the run in ``folder`` (its ``results.csv``)."""
    import pandas as pd

    df = pd.read_csv(Path(folder) / "results.csv", usecols=["t_s", "beta_counts", "ref_counts", "u_ctrl_V"])
    t = df.t_s.to_numpy()
    return Series(t=t, e=df.beta_counts.to_numpy() - df.ref_counts.to_numpy(), u=df.u_ctrl_V.to_numpy(),
                  y=df.beta_counts.to_numpy(), r=df.ref_counts.to_numpy())


@dataclass(frozen=True)
class ScenarioRun:
    """One run of a built-in scenario: its summary and the folder it was written to."""

    name: str
    summary: Summary
    folder: Path

    @classmethod
    def read(cls, name: str, folder: str | Path) -> ScenarioRun:
        """The run ``pneumo run`` (or ``pneumo demo``) wrote into ``folder``."""
        folder = Path(folder)
        return cls(name, cast(Summary, json.loads((folder / "summary.json").read_text())), folder)

    def lattice(self, variant: float | None = None) -> LatticeSummary:
        """The lattice's J_N (eq. 15) of the run, or of its ``compare_nominal`` run at ``variant``
        [counts]."""
        if variant is None:
            return self.summary.get("offline", {})
        variants = self.summary.get("variants", {})
        key = f"{variant:g}"
        if key not in variants:
            raise ValueError(f"{self.name}: no compare_nominal run at beta = {key} counts in {self.folder / 'summary.json'} "
                             f"(it has {', '.join(variants) or 'none'}); add {key} to the scenario's compare_nominal")
        return variants[key]

    def series(self) -> Series:
        """The run's :class:`Series` (its ``results.csv``)."""
        return read_series(self.folder)


def lattice_J(lat: LatticeSummary) -> dict[int, float]:
    """J_N by order N (eq. 15) of a :class:`~cosim.summary.LatticeSummary`."""
    return {int(k): v for k, v in lat["lattice_J"].items()}


@dataclass(frozen=True)
class ReportJobs:
    """The report's studies that need no run of the built-in scenarios
    (:func:`studies.report.report_jobs`)."""

    gravity: dict[str, Any]        # studies.report.gravity_ensemble
    mrac: list[dict[str, Any]]     # studies.mrac_study.mrac_sweep rows
    ripple: list[dict[str, Any]]   # studies.ripple_study rows
    exact: list[dict[str, Any]]    # studies.report.exact_plant_rows
