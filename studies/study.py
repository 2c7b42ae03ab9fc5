"""Linearisation study along the stroke (``pneumo study linearise``).

For every arm angle of a range:

* the pressure-loop time constant ``tau`` of the linearised plant beside eq. 10 (with the model's
  own volumes and valve gain, and in the paper's form ``tau_mid * 4 s (1 - s)``, ``s = y/st``);
* poles and zeros of the ZOH-discretised controller plant (D/A volts -> counts, 91 Hz);
* Bode plots at a few angles (full model and section 5's third-order model);
* the model order the lattice filter picks on simulated identification data: the Fig. 3
  experiment (lead compensator, 2 Hz + fast sine) co-simulated on the built-in plant FMU at that
  angle, ``J_N`` at step ``lattice_step`` for orders 1..n_max, and the order it supports, by two
  rules:

  - ``lattice_order`` (the noise-floor rule, :func:`floor_order`): the smallest order whose
    residual is down to the encoder's quantisation noise. With the reading ``y_m = y + v``, ``v``
    the truncation error (variance 1/12 count^2), the equation error of an exact model of order
    ``m`` is ``A(q^-1) v``, so ``J_m`` cannot fall much below ``n_eq / 12 * sum_{i=0..m} a_i^2``
    (``a_0 = 1``) without fitting noise; the ratio ``R_m = J_m`` over that floor is ~1 once the
    model explains everything but the sensor (``R_m <= floor_ratio``, 1.2);
  - ``lattice_order_10pct`` (the relative rule, :func:`pick_order`): the smallest order after which
    one more order lowers ``J_N`` by less than ``threshold`` (10 %). With the covariance window
    every further order keeps fitting the coloured quantisation noise, so this rule drifts to the
    largest orders (5 of 6 along the whole stroke).

Outputs: ``study.csv`` (one row per angle), ``tau.png``, ``poles_zeros.png``, ``bode.png``,
``lattice_order.png`` and ``study.json``.
"""
from __future__ import annotations

import io
import math
import warnings
from pathlib import Path
from typing import Literal

import numpy as np

from common.atomic import atomic_write_bytes, atomic_write_json, save_figure


PlantKind = Literal["builtin", "fmu", "casadi"]   # cosim.scenario.PlantSpec.kind

def pick_order(J: dict, threshold: float = 0.1) -> int:
    """Smallest order m whose successor improves ``J_N`` by less than ``threshold`` (relative)."""
    orders = sorted(int(k) for k in J)
    vals = {int(k): float(v) for k, v in J.items()}
    for m in orders[:-1]:
        if vals[m] <= 0 or (vals[m] - vals[m + 1]) / vals[m] < threshold:
            return m
    return orders[-1]


#: variance of the encoder's quantisation error, count^2 (uniform over one count: truncation or
#: rounding alike)
Q_VAR = 1.0 / 12.0


def floor_ratios(J: dict, theta: dict, n_eq: int, q_var: float = Q_VAR) -> dict:
    """``{m: R_m}``: ``J_m`` over the quantisation-noise floor ``n_eq * q_var * sum a_i^2`` of the
    order-``m`` model itself (``a_0 = 1``; ``theta[m] = [a1..am, b1..bm]``)."""
    out = {}
    for k, v in J.items():
        m = int(k)
        th = theta.get(m, theta.get(str(m)))
        if th is None or n_eq <= 0:
            continue
        a = np.asarray(th, dtype=float)[:m]
        floor = n_eq * q_var * (1.0 + float(np.sum(a * a)))
        out[m] = float(v) / floor
    return out


def floor_order(J: dict, theta: dict, n_eq: int, q_var: float = Q_VAR, floor_ratio: float = 1.2):
    """Smallest order whose ``J_N`` is within ``floor_ratio`` of its quantisation-noise floor
    (:func:`floor_ratios`); ``None`` when no order gets there (the model misses more than the
    sensor's noise at every order tried)."""
    R = floor_ratios(J, theta, n_eq, q_var)
    for m in sorted(R):
        if R[m] <= floor_ratio:
            return m
    return None


def identification_lattice(beta: float, n_max: int = 6, duration: float = 4.0,
                           plant: PlantKind = "builtin",
                           lattice_step: int = 300) -> dict:
    """``{"J": {order: J_N}, "theta": {order: [a.., b..]}, "n_eq": equations}`` from the Fig. 3
    experiment co-simulated at ``beta`` (counts); ``{"error": message}`` if the run failed."""
    from cosim.master import Master
    from cosim.runner import offline_analysis
    from cosim.scenario import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario("paper-fig3")
    sc.reference.nominal = float(beta)
    sc.duration = duration
    sc.plant.kind = plant
    sc.outputs.identify_order = 0
    sc.outputs.lattice_nmax = n_max
    sc.outputs.lattice_step = lattice_step
    res = Master(sc).setup().run()
    if res.status != "ok":
        return {"error": res.message}
    off = offline_analysis(res)
    if "error" in off:
        return {"error": off["error"]}
    return {"J": off.get("lattice_J", {}), "theta": off.get("lattice_theta", {}),
            "n_eq": int(off.get("lattice_equations", 0))}


def lattice_row(beta: float, n_max: int = 6, plant: PlantKind = "builtin", threshold: float = 0.1,
                floor_ratio: float = 1.2) -> dict:
    """The lattice columns of one angle of the study: ``J1..``, ``R1..`` (J_N over its noise floor,
    :func:`floor_ratios`), ``lattice_order`` (:func:`floor_order`) and ``lattice_order_10pct``
    (:func:`pick_order`); ``{"lattice_error": message}`` if the run failed."""
    ident = identification_lattice(beta, n_max=n_max, plant=plant)
    if "error" in ident:
        return {"lattice_error": ident["error"]}
    J = ident["J"]
    row = {f"J{k}": v for k, v in J.items()}
    R = floor_ratios(J, ident["theta"], ident["n_eq"])
    row.update({f"R{m}": v for m, v in R.items()})
    row["lattice_order"] = floor_order(J, ident["theta"], ident["n_eq"], floor_ratio=floor_ratio)
    row["lattice_order_10pct"] = pick_order(J, threshold)
    return row


def run_study(betas, out_dir, params=None, bode_betas=(200, 600, 1000), n_max: int = 6,
              threshold: float = 0.1, lattice: bool = True, plant: PlantKind = "builtin", progress: bool = False,
              floor_ratio: float = 1.2) -> dict:
    import pandas as pd

    from models.parameters import ParameterSet
    from models.study import sweep

    params = params or ParameterSet.paper()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lins = sweep(betas, params)
    stroke = params["stroke"]
    mid_i = int(np.argmin([abs(l.trim.beta_counts - params["beta_mid_counts"]) for l, _ in lins]))
    mid = lins[mid_i][0]
    lead = _lead_tf(lins[mid_i][1])
    rows = []
    it = lins
    if progress:
        from tqdm import tqdm

        it = tqdm(lins, desc="angles", unit="beta")
    for lin, dis in it:
        s = lin.trim.outputs["x_piston"] / stroke
        row = {"beta_counts": lin.trim.beta_counts, "tau_s": lin.tau, "tau_eq10_model_s": lin.tau_eq10,
               "tau_eq10_paper_s": mid.tau * 4 * s * (1 - s), "piston_fraction": s,
               "J_hat": dis.reduced.J_hat,
               "max_pole_abs": float(np.max(np.abs(dis.poles))),
               "min_zero_abs": float(np.min(np.abs(dis.zeros))) if len(dis.zeros) else math.nan,
               "max_zero_abs": float(np.max(np.abs(dis.zeros))) if len(dis.zeros) else math.nan,
               **_lead_margins(lead, dis)}
        if lattice:
            row.update(lattice_row(lin.trim.beta_counts, n_max, plant, threshold, floor_ratio))
        rows.append(row)
    df = pd.DataFrame(rows)
    buf = io.StringIO()
    df.to_csv(buf, index=False)
    atomic_write_bytes(out / "study.csv", buf.getvalue().encode())
    _plot_tau(df, out / "tau.png")
    _plot_poles_zeros(lins, out / "poles_zeros.png")
    _plot_bode([p for p in lins if p[0].trim.beta_counts in set(bode_betas)] or [lins[0], lins[-1]], out / "bode.png")
    plots = ["tau.png", "poles_zeros.png", "bode.png"]
    if lattice and "lattice_order" in df:
        _plot_orders(df, out / "lattice_order.png", threshold, floor_ratio)
        plots.append("lattice_order.png")
    summary = {"betas": [float(b) for b in betas], "threshold": threshold, "floor_ratio": floor_ratio,
               "q_var_counts2": Q_VAR, "n_max": n_max,
               "rows": df.replace({np.nan: None}).to_dict(orient="records"), "plots": plots}
    atomic_write_json(out / "study.json", summary)
    return summary


def _lead_tf(dis_mid):
    """The fixed lead the scenarios run before adaptation (designed at midstroke, 2 Hz, 45 deg) as
    a python-control TF: ``u = -C(z) e`` with ``C = P(z^-1) / L(z^-1)`` (eq. 12)."""
    import control

    from controller import design_lead

    r = dis_mid.reduced
    lead = design_lead(r.J_hat, r.tau, dis_mid.Ts)
    return control.tf(lead.p, lead.l, dis_mid.Ts)


def _lead_margins(C, dis) -> dict:
    """Gain and phase margins of the midstroke lead on the plant at this angle (python-control)."""
    import control

    # the frequency-response method: the polynomial one is ill-conditioned for a 6th-order
    # discrete plant with poles near z = 1 (python-control falls back to it with a warning)
    gm, pm, _, _, wcp, _ = control.stability_margins(C * dis.to_control(), method="frd")
    db = 20 * math.log10(gm) if gm and math.isfinite(gm) else math.inf
    return {"lead_gain_margin_dB": float(db), "lead_phase_margin_deg": float(pm),
            "lead_crossover_hz": float(wcp / (2 * math.pi)) if math.isfinite(wcp) else math.nan}


def _subplots(*args, figsize=None, **kw):
    """``(fig, axes)`` on a bare Figure: no pyplot, no backend forced."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kw)


def _plot_tau(df, path):
    fig, ax = _subplots(figsize=(7, 4))
    ax.plot(df.beta_counts, df.tau_s * 1e3, "o-", label="linearised pressure loop")
    ax.plot(df.beta_counts, df.tau_eq10_model_s * 1e3, "--", label="eq. 10, model volumes and valve gain")
    ax.plot(df.beta_counts, df.tau_eq10_paper_s * 1e3, ":", label="eq. 10, tau_mid 4 s(1-s)")
    ax.set_xlabel("beta [counts]")
    ax.set_ylabel("tau [ms]")
    ax.set_title("Pressure-loop time constant against position")
    ax.grid(True, alpha=0.4)
    ax.legend()
    save_figure(fig, path)


def _plot_poles_zeros(lins, path):
    fig, (a1, a2) = _subplots(1, 2, figsize=(11, 4.5))
    fig.set_layout_engine("constrained")  # room for the colour bar between the panels
    th = np.linspace(0, 2 * np.pi, 200)
    a1.plot(np.cos(th), np.sin(th), "0.6", lw=0.8)
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    betas = np.array([l.trim.beta_counts for l, _ in lins])
    for (lin, dis), c in zip(lins, (betas - betas.min()) / max(np.ptp(betas), 1)):
        a1.plot(dis.poles.real, dis.poles.imag, "x", color=cmap(c), ms=5)
        if len(dis.zeros):
            a1.plot(dis.zeros.real, dis.zeros.imag, "o", mfc="none", color=cmap(c), ms=5)
        a2.plot(np.full(len(dis.poles), lin.trim.beta_counts), np.abs(dis.poles), "kx", ms=4)
        if len(dis.zeros):
            a2.plot(np.full(len(dis.zeros), lin.trim.beta_counts), np.abs(dis.zeros), "o", mfc="none", color="C3", ms=4)
    a1.set_aspect("equal")
    a1.set_xlim(-3.5, 1.5)
    a1.set_title("z-plane: poles (x), zeros (o)")
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    cb = fig.colorbar(ScalarMappable(Normalize(betas.min(), betas.min() + max(np.ptp(betas), 1)), cmap),
                      ax=a1, fraction=0.046, pad=0.04)
    cb.set_label("beta [counts]")
    a1.grid(True, alpha=0.4)
    a2.set_yscale("log")
    a2.set_xlabel("beta [counts]")
    a2.set_ylabel("|z|")
    a2.set_title("pole (x) and zero (o) magnitudes")
    a2.grid(True, alpha=0.4)
    save_figure(fig, path)


def _plot_bode(lins, path):
    """Bode plots of the controller plant and of eq. 18's reduced model (python-control)."""
    import control

    fig, (am, ap) = _subplots(2, 1, figsize=(7, 6), sharex=True)
    for i, (lin, dis) in enumerate(lins):
        T = dis.Ts
        f = np.logspace(-1, np.log10(0.5 / T), 300)
        for sys_, ls, lab in ((dis.to_control(), "-", "full"), (dis.reduced.to_control(), "--", "reduced (eq. 18)")):
            resp = control.frequency_response(sys_, 2 * np.pi * f)
            mag, ph = np.asarray(resp.magnitude).ravel(), np.asarray(resp.phase).ravel()
            am.loglog(f, mag, ls, color=f"C{i}", label=f"beta {lin.trim.beta_counts:g}, {lab}")
            ph = np.unwrap(ph) * 180 / np.pi
            ph -= 360.0 * np.ceil(ph[0] / 360.0)  # start in (-360, 0]: a lagging plant
            ap.semilogx(f, ph, ls, color=f"C{i}")
    am.set_ylabel("|G| [counts/V]")
    am.set_title("Controller plant (D/A volts -> counts), 91 Hz ZOH")
    am.legend(fontsize=7)
    ap.set_ylabel("phase [deg]")
    ap.set_xlabel("frequency [Hz]")
    for a in (am, ap):
        a.grid(True, which="both", alpha=0.3)
    save_figure(fig, path)


def _plot_orders(df, path, threshold, floor_ratio=1.2):
    from matplotlib.ticker import MaxNLocator

    fig, (a1, a4, a2, a3) = _subplots(4, 1, figsize=(7, 10), sharex=True)
    a1.plot(df.beta_counts, df.lattice_order, "ko-", label=f"noise floor: J_N <= {floor_ratio:g} x floor")
    if "lattice_order_10pct" in df:
        a1.plot(df.beta_counts, df.lattice_order_10pct, "s--", color="0.5", ms=4,
                label=f"next order improves J_N by < {threshold:.0%}")
    a1.yaxis.set_major_locator(MaxNLocator(integer=True))
    a1.set_ylabel("order picked")
    a1.set_title("Lattice order against beta")
    a1.legend(fontsize=7)
    rcols = sorted([c for c in df.columns if c.startswith("R") and c[1:].isdigit()], key=lambda c: int(c[1:]))
    for c in rcols:
        a4.semilogy(df.beta_counts, df[c], label=c.replace("R", "order "))
    a4.axhline(floor_ratio, color="0.5", ls="--", lw=0.8)
    a4.set_ylabel("J_N / noise floor")
    if rcols:
        a4.legend(fontsize=7, ncol=3)
    jcols = sorted([c for c in df.columns if c.startswith("J") and c[1:].isdigit()], key=lambda c: int(c[1:]))
    for c in jcols:
        a2.semilogy(df.beta_counts, df[c], label=c.replace("J", "order "))
    a2.set_ylabel("J_N at step 300")
    a2.legend(fontsize=7, ncol=3)
    for lo, hi in ((1, 2), (2, 3), (3, 4)):
        if f"J{lo}" in df and f"J{hi}" in df:
            a3.plot(df.beta_counts, 1 - df[f"J{hi}"] / df[f"J{lo}"], "o-", ms=3, label=f"order {lo} -> {hi}")
    a3.axhline(threshold, color="0.5", ls="--", lw=0.8)
    a3.set_ylabel("relative drop of J_N")
    a3.set_xlabel("beta [counts]")
    a3.legend(fontsize=7)
    for a in (a1, a4, a2, a3):
        a.grid(True, alpha=0.4)
    save_figure(fig, path)
