"""Linearisation along the stroke: tau(beta) and the poles of the controller's plant.

Feeds ``pneumo linearize --sweep`` and the linearisation study.
"""
from __future__ import annotations

import numpy as np

from .discretize import Discretization, discretize
from .linearize import Linearization, linearize
from .parameters import ParameterSet
from .plant import build_plant


def operating_point_report(beta_counts: float, params: ParameterSet) -> dict:
    """Everything ``pneumo linearize --json`` prints, as plain Python types."""
    lin = linearize(beta_counts, params)
    dis = discretize(lin, params.Ts)
    return report_dict(lin, dis, params)


def report_dict(lin: Linearization, dis: Discretization, params: ParameterSet) -> dict:
    ra, rb = dis.reduced.arma()
    return {
        "beta_counts": float(lin.trim.beta_counts),
        "operating_point": {k: float(v) for k, v in lin.trim.x_si.items()},
        "u_trim_V": float(lin.trim.u),
        "dp_trim_Pa": float(lin.trim.dp),
        "state_names": list(lin.state_names),
        "state_units": list(lin.state_units),
        "input": "valve voltage u_valve [V] (A, B, C, D: open loop, SI states)",
        "outputs": ["beta [rad]", "dp [Pa]"],
        "A": lin.A.tolist(),
        "B": lin.B.tolist(),
        "C": lin.C.tolist(),
        "D": lin.D.tolist(),
        "Ts": float(dis.Ts),
        "discrete_input": "D/A voltage [V] with the analog pressure loop closed; output beta [counts]",
        "Ad": dis.Ad.tolist(),
        "Bd": dis.Bd.tolist(),
        "poles_continuous": _complex_list(lin.poles_closed_pressure_loop),
        "poles_open_loop": _complex_list(lin.poles_open_loop),
        "poles_discrete": _complex_list(dis.poles),
        "zeros_discrete": _complex_list(dis.zeros),
        "tau_pressure_loop_s": float(lin.tau),
        "tau_eq10_s": float(lin.tau_eq10),
        "kp_V_per_Pa": float(lin.kp),
        "arma_full": {"a": dis.a.tolist(), "b": dis.b.tolist()},
        "reduced": {
            "J_hat": float(dis.reduced.J_hat),
            "J_hat_unit": "V.s2/count",
            "tau_s": float(dis.reduced.tau),
            "arma": {"a": ra.tolist(), "b": rb.tolist()},
        },
    }


def _complex_list(z) -> list:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.sort_complex(np.asarray(z))]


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
