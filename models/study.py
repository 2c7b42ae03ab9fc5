"""Linearisation along the stroke: tau(beta) and the poles of the controller's plant.

Feeds ``pneumo linearize --sweep`` and the linearisation study.
"""
from __future__ import annotations

import numpy as np

from .discretize import Discretization, discretize
from .linear_report import report_dict
from .linearization import Linearization, linearize
from .parameters import ParameterSet
from .plant import build_plant


def operating_point_report(beta_counts: float, params: ParameterSet) -> dict:
    """Everything ``pneumo linearize --json`` prints, as plain Python types."""
    lin = linearize(beta_counts, params)
    dis = discretize(lin, params.Ts)
    return report_dict(lin, dis, params)


def sweep(betas, params: ParameterSet) -> list[tuple[Linearization, Discretization]]:
    """Linearise and discretise at every angle in ``betas`` (counts), sharing one plant build."""
    model = build_plant(params.options)
    out = []
    for b in betas:
        lin = linearize(float(b), params, model)
        out.append((lin, discretize(lin, params.Ts)))
    return out


def plot_sweep(results, path, params: ParameterSet) -> None:
    """tau against beta beside eq. 10's shape, and the continuous poles against beta."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from common.atomic import save_figure

    betas = np.array([lin.trim.beta_counts for lin, _ in results])
    taus = np.array([lin.tau for lin, _ in results])
    tau10 = np.array([lin.tau_eq10 for lin, _ in results])
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    ax1.plot(betas, taus * 1e3, "o-", label="linearised pressure loop")
    ax1.plot(betas, tau10 * 1e3, "--", label="eq. 10 with the model's valve gain")
    ax1.set_ylabel("tau [ms]")
    ax1.set_title("Pressure-loop time constant along the stroke")
    ax1.grid(True)
    ax1.legend()
    for lin, _ in results:
        poles = lin.poles_closed_pressure_loop
        ax2.plot(np.full(len(poles), lin.trim.beta_counts), poles.real, "k.", ms=4)
    ax2.set_yscale("symlog", linthresh=1.0)
    ax2.set_xlabel("beta [counts]")
    ax2.set_ylabel("Re(pole) [1/s]")
    ax2.set_title("Poles with the pressure loop closed")
    ax2.grid(True)
    save_figure(fig, path)
    plt.close(fig)
