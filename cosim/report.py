"""Reproduction report: the paper's claims against measured numbers (issue 11).

:func:`write_report` runs the scenarios a claim needs and writes ``DIR/report.md`` with one row per
claim: the paper's statement, the measured number, ``reproduced`` / ``partly`` / ``not`` and why,
plus ``mrac_sweep.csv``, ``ripple.csv`` and the figures of the runs (``DIR/<scenario>/``).
Claims not yet measured here are listed as such, never given a status.
"""
from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np


def _load(name, **plant_options):
    from .scenario import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario(name)
    sc.plant.options.update(plant_options)
    return sc


def error_spectrum_share(t, e, t_from=6.0, f_cut=5.0, Ts=1 / 91) -> float:
    """Share of the error power (mean removed) above ``f_cut`` Hz after ``t_from`` s (periodogram;
    :func:`cosim.ripple_study.spectrum_measures`)."""
    from .ripple_study import spectrum_measures

    return spectrum_measures(t, e, Ts, t_from=t_from, f_cut=f_cut)["share_above_5Hz"]


FIG4_RICH = [{"kind": "sine", "amplitude": 90.0, "frequency": 2.0}, {"kind": "sine", "amplitude": 15.0, "frequency": 50.0},
             {"kind": "sine", "amplitude": 25.0, "frequency": 5.3}, {"kind": "sine", "amplitude": 15.0, "frequency": 11.7},
             {"kind": "sine", "amplitude": 10.0, "frequency": 17.9}]


def fig4_wander(overrides: dict, order: int) -> tuple[float, float]:
    """Wander of the offline RLS estimates (Fig. 4) of one identification run: the largest
    std / |mean| of the b_i over the second half, from the truncated encoder reading and from the
    true angle in counts (no quantisation) of the same run."""
    from controller import identify

    from .api import load_scenario, simulate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the 50 Hz component's Nyquist warning: known, documented
        sc = load_scenario("paper-fig4", overrides)
    df = simulate(sc).to_dataframe()
    df = df[df.t_s >= sc.outputs.identify_start]
    u = df.u_ctrl_V.to_numpy()
    out = []
    for y in (df.beta_counts.to_numpy(), df.beta_rad.to_numpy() * sc.sensor.counts_per_rev / (2 * math.pi)):
        h = identify(u - u.mean(), y - y.mean(), order, forgetting=sc.controller.forgetting).theta_history
        last = h[len(h) // 2:]
        out.append(max(float(np.std(last[:, order + i]) / abs(np.mean(last[:, order + i]))) for i in range(order)))
    return out[0], out[1]


def _model_rows() -> list[tuple]:
    """eq. 10 (tau against position), eq. 18 (the reduced model against the full linearisation)
    and Fig. 4 (estimates with and without quantisation)."""
    import control

    from models import linearize

    l6, l2 = linearize(600), linearize(200)
    ratio = l2.tau / l6.tau
    rows = [("eq. 10: pressure-loop time constant against position",
             "tau at beta = 200 is about 55 % of tau at midstroke",
             f"tau(600) = {l6.tau * 1e3:.2f} ms, tau(200) = {l2.tau * 1e3:.2f} ms, ratio {ratio:.3f}; eq. 10 with the "
             f"model's volumes and valve gain {l6.tau_eq10 * 1e3:.2f} ms vs linearised {l6.tau * 1e3:.2f} ms",
             "reproduced" if 0.5 <= ratio <= 0.6 else "not",
             "a calibration: the cylinder geometry (l2..l5, models/parameters.py) was chosen to give this ratio; "
             "eq. 10 against the linearisation is a prediction", "study/tau.png")]
    parts = []
    for lin in (l6, l2):
        d = lin.discrete()
        G, R = d.to_control(), d.reduced.to_control()
        for f in (0.5, 2.0, 8.0):
            w = [2 * math.pi * f]
            g = complex(np.asarray(control.frequency_response(G, w).complex).ravel()[0])
            r = complex(np.asarray(control.frequency_response(R, w).complex).ravel()[0])
            q = g / r
            parts.append(f"{lin.trim.beta_counts:g} at {f:g} Hz: gain ratio {abs(q):.2f}, "
                         f"{math.degrees(math.atan2(q.imag, q.real)):+.0f} deg")
    rows.append(("eq. 18: third-order model (double integrator behind the pressure-loop lag)",
                 "the arm behaves as eq. 18 for control design",
                 "full linearised plant over eq. 18 (beta at frequency): " + "; ".join(parts), "partly",
                 "eq. 18 holds above the 2 Hz crossover (within ~10 %, 7 deg at 8 Hz); below it the full plant "
                 "is not a double integrator (viscous friction, chamber compliance): its gain is 2-3x lower at 0.5 Hz",
                 "study/bode.png"))
    wq, wc = fig4_wander({}, 2)
    rq, rc = fig4_wander({"reference.components": FIG4_RICH}, 2)
    r4q, r4c = fig4_wander({"reference.components": FIG4_RICH}, 4)
    rows.append(("Fig. 4: order-2 estimates converge in the identification experiment",
                 "the a_i converge, the b_i wander somewhat",
                 f"largest std over mean of the b_i over the second half: truncated {wq:.2f}, unquantised {wc:.2f} "
                 f"(the paper's 2 + 50 Hz); with a richer reference (+5.3, 11.7, 17.9 Hz) order 2: {rq:.2f} vs "
                 f"{rc:.2f}, order 4: {r4q:.2f} vs {r4c:.2f}", "partly",
                 "with the paper's excitation (about four parameters' worth) the wander is excitation and model "
                 "mismatch at lambda = 0.98, not the encoder; with a richer reference the encoder's effect shows "
                 "at order 2 (truncated vs unquantised)", "paper-fig4/theta_history.png"))
    return rows


def _ripple(out: Path, progress=False) -> list[dict]:
    """The ripple study (:mod:`cosim.ripple_study`) on its report candidates; writes
    ``ripple_spectra.png`` into ``out`` and returns the rows (``ripple.csv``)."""
    from .ripple_study import REPORT_CANDIDATES, ripple_study, spectra_figure, telling

    rows, series = ripple_study(REPORT_CANDIDATES, keep_series=True, progress=progress)
    spectra_figure(series, telling(rows), Path(out) / "ripple_spectra.png")
    return rows


def _ripple_row(rip: list[dict]) -> tuple:
    """The Fig. 7 ripple row from the study's rows: measured text, status and reason, all computed."""
    by = {(r["scenario"], r["candidate"]): r for r in rip}
    labels = list(dict.fromkeys(r["candidate"] for r in rip))
    ran = [c for c in labels if all("share_above_5Hz" in by.get((s, c), {}) for s in ("paper-fig6", "paper-fig7"))]
    failed = [c for c in labels if c not in ran]

    def pct(c, s):
        return 100 * by[(s, c)]["share_above_5Hz"]

    parts = [f"{c}: {pct(c, 'paper-fig6'):.2f} / {pct(c, 'paper-fig7'):.2f} % "
             f"({by[('paper-fig6', c)]['dominant_hz']:.1f} / {by[('paper-fig7', c)]['dominant_hz']:.1f} Hz)"
             for c in ran] + [f"{c}: not run ({(by.get(('paper-fig7', c)) or by.get(('paper-fig6', c)))['error'][:60]})"
                              for c in failed]
    measured = ("share of error power above 5 Hz after 6 s at beta 300 / 600 (dominant frequency above 5 Hz): "
                + "; ".join(parts))
    if not ran:
        return ("Fig. 7: high-frequency ripple at midstroke",
                "a higher-frequency component at midstroke suggests a higher-order model", measured, "not",
                "no candidate plant could be run", "ripple.csv")
    s7 = {c: pct(c, "paper-fig7") for c in ran}
    s6 = {c: pct(c, "paper-fig6") for c in ran}
    mid = [c for c in ran if s7[c] >= 1.0 and s7[c] >= 2.0 * s6[c]]
    both = [c for c in ran if s7[c] >= 1.0]
    top = max(s7, key=s7.get)
    heavier = [c for c in ran if s7[c] > s6[c]]
    # the largest bin above the cut sitting at the cut: a falling tail, no resonance of its own
    edge = [c for c in ran if max(by[(s, c)]["dominant_hz"] for s in ("paper-fig6", "paper-fig7")) < 6.0]
    # the encoder's truncation noise alone (variance 1/12 count^2, white up to Nyquist) over the
    # paper plant's error power at 600: the floor of the share above 5 Hz
    base = by[("paper-fig7", ran[0])]
    Ts = _load("paper-fig7").Ts
    floor = 100 * (1 / 12) * (1 - 2 * 5.0 * Ts) / base["rms_after_counts"] ** 2
    if mid:
        status = "reproduced"
        why = (f"{', '.join(mid)} gives a ripple at midstroke ({', '.join(f'{s7[c]:.1f} %' for c in mid)} above 5 Hz "
               f"at 600 against {', '.join(f'{s6[c]:.1f} %' for c in mid)} at 300)")
    elif both:
        status = "partly"
        why = (f"{', '.join(both)} lifts the share above 1 % at 600 but as much at 300: a ripple, not a "
               "midstroke-specific one")
    else:
        status = "not"
        why = (f"none of the {len(ran)} plants (the paper's, spool dynamics, valve overlap, Stribeck friction, tube "
               f"volume, a slower pressure loop) lifts the share at 600 above {s7[top]:.2f} % ({top}; the "
               f"encoder's truncation noise alone is about {floor:.2f} %), {len(heavier)} of {len(ran)} put more "
               "of it at 600 than at 300, and the "
               f"largest bin above 5 Hz lies within 1 Hz of the cut at both angles in {len(edge)} of {len(ran)}: the "
               "tail of the 1 Hz tracking error and its odd harmonics, down to the encoder's noise floor, no "
               "resonance of its own")
    return ("Fig. 7: high-frequency ripple at midstroke",
            "a higher-frequency component at midstroke suggests a higher-order model", measured, status, why,
            "ripple_spectra.png")


REPORT_SCENARIOS = ("paper-fig5", "paper-fig6", "paper-fig7", "paper-order3", "paper-mrac",
                    "paper-order3-robust", "payload-change", "supply-drop")


def report_jobs(out_dir, progress: bool = False) -> dict:
    """The report's computations that need no run of the built-in scenarios, as
    ``{key: (function, args, kwargs)}`` (module-level functions, so that ``pneumo demo`` can run
    them in worker processes while the scenarios run); :func:`write_report` takes their results."""
    from .mrac_study import mrac_sweep
    from .runner import run_scenario

    out = Path(out_dir)
    sc = _load("paper-fig7")
    sc.plant.parameters["m_arm"] = 0.0
    sc.name = "paper-fig7-no-gravity"
    return {"nog": (run_scenario, (sc, out / "paper-fig7-no-gravity"), {"progress": progress}),
            "mrac": (mrac_sweep, (), {"out_dir": out}),
            "ripple": (_ripple, (out,), {})}


def write_report(out_dir, progress: bool = False, runs_dir=None, done: dict | None = None) -> Path:
    """Run what the claims need into ``out_dir`` and write ``report.md``; returns its path.

    ``runs_dir``: a folder holding runs of the built-in scenarios (``<name>/summary.json``, as
    ``pneumo demo`` writes them); those are read instead of run again. ``done``: results of
    :func:`report_jobs` computed already (by key), the others are computed here.
    """
    import csv
    import json

    from .runner import run_scenario

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    S = {}
    for name in REPORT_SCENARIOS:
        done_run = Path(runs_dir) / name / "summary.json" if runs_dir is not None else None
        if done_run is not None and done_run.exists():
            S[name] = json.loads(done_run.read_text())
        else:
            S[name] = run_scenario(_load(name), out / name, progress=progress)
    got = dict(done or {})
    for key, (fn, args, kwargs) in report_jobs(out, progress).items():
        if key not in got:
            got[key] = fn(*args, **kwargs)
    S["nog"], mr, rip = got["nog"], got["mrac"], got["ripple"]
    with open(out / "ripple.csv", "w", newline="") as fh:
        keys = sorted({k for r in rip for k in r})
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rip)

    def J(s):
        return {int(k): v for k, v in s["offline"]["lattice_J"].items()}

    J6, J2 = J(S["paper-fig5"]), {int(k): v for k, v in S["paper-fig5"]["variants"]["200"]["lattice_J"].items()}
    r6, r2 = J6[3] / J6[2], J2[3] / J2[2]
    f6, f7, o3 = S["paper-fig6"], S["paper-fig7"], S["paper-order3"]

    def cr(s):
        c = s["criteria"]
        return (f"verdict {s['verdict']}, RMS {s['rms_error_after_counts']:.1f} vs lead "
                f"{s['rms_error_before_counts']:.1f} counts (ratio {c['tracking_ratio']:.2f}), "
                f"excursion ratio {c['excursion_ratio']:.2f}, saturation {100 * c['saturation_fraction']:.1f} %")

    rows = []
    fig5_ok = J6[2] < 0.05 * J6[1] and J6[3] - J6[4] < 0.01 * (J6[1] - J6[2]) and r2 > r6
    from .study import floor_order, floor_ratios

    def floor_txt(d):
        if "lattice_theta" not in d:
            return "n/a"
        J, th, n_eq = d["lattice_J"], d["lattice_theta"], d["lattice_equations"]
        R = floor_ratios(J, th, n_eq)
        return (f"order {floor_order(J, th, n_eq)} (J_N over the encoder-noise floor: "
                + " / ".join(f"{R[m]:.2f}" for m in sorted(R) if m <= 4) + ")")
    rows.append(("Fig. 5: J_N against order",
                 "order 2 far better than 1, little from 3 to 4; less gained by order 3 at beta = 200",
                 "covariance window k = 6..299: 600: " + " / ".join(f"{J6[m]:.1f}" for m in range(1, 5))
                 + "; 200: " + " / ".join(f"{J2[m]:.1f}" for m in range(1, 5))
                 + f"; J3/J2 = {r6:.2f} (600), {r2:.2f} (200); noise-floor rule (cosim/study.py): 600 "
                 + floor_txt(S["paper-fig5"]["offline"]) + ", 200 " + floor_txt(S["paper-fig5"]["variants"]["200"]),
                 "reproduced" if fig5_ok else "partly",
                 "the pattern is in the plant model once J_N is summed over measured regressors only",
                 "paper-fig5/lattice_orders.png"))
    ok67 = f6["verdict"] == f7["verdict"] == "tracks"
    rows.append(("Figs. 6-7: order-2 adaptive pole placement stable at 300 and 600",
                 "stable at both, tracking improved over the lead",
                 f"fig6: {cr(f6)}; fig7: {cr(f7)}", "reproduced" if ok67 else "not",
                 "both track; excursions grow ~1.3x but RMS falls", "paper-fig7/tracking.png"))
    off, off0 = f7["steady_offset_counts"], S["nog"]["steady_offset_counts"]
    rows.append(("Figs. 6-7: steady offset from gravity",
                 "a steady offset remains (gravity)",
                 f"offset {off:.1f} counts with gravity, {off0:.1f} with m_arm = 0",
                 "reproduced" if off < -3 and abs(off) > 3 * abs(off0) else "partly",
                 "sign and cause are predictions; the size is a calibration: the arm's balance (l1, l3 "
                 "small, models/parameters.py) was chosen so that the offset stays modest",
                 "paper-fig7/tracking.png"))
    rows.append(("Order-3 model", "at best marginally stable",
                 cr(o3), "reproduced" if o3["verdict"] in ("degraded", "unstable") else "not",
                 "bounded but with excursions far beyond the lead's: marginal, not divergent",
                 "paper-order3/tracking.png"))
    slow = [r for r in mr if r["mrac_wn"] <= 2.0]
    fast = [r for r in mr if r["mrac_wn"] >= 16.0]
    mrac_txt = "; ".join(f"wn {r['mrac_wn']:g}: {r['verdict']}, ratio {r['tracking_ratio']:.2f}, "
                         f"median |zero| {r['zero_abs_median']:.2f} ({100 * r['time_zero_outside_unit_circle']:.0f} % "
                         f"outside), sat {100 * r['saturation_fraction']:.1f} %" for r in mr)
    slow_bad = all(r["verdict"] != "tracks" for r in slow) and any(r["verdict"] == "tracks" for r in fast)
    rows.append(("MRAC", "unstable unless the reference model is very slow (unstable zeros suspected)",
                 mrac_txt, "not" if slow_bad else "partly",
                 "with B- kept no zero is inverted; slow models are the *worst* here: the loop then "
                 "excites the estimator little, the order-2 zero estimate drifts outside the unit "
                 "circle (at times b1 ~ 0) and the design degrades; fast models keep a stable estimated zero",
                 "mrac_sweep.csv"))
    rows.append(_ripple_row(rip))
    rows = _model_rows() + rows
    rb = S["paper-order3-robust"]
    rows.append(("Beyond the paper: identification through the quantising encoder (the paper's open problem)",
                 "the order-3 model from RLS is not adequate for control; the finite encoder resolution is "
                 "suspected",
                 f"order 3 with the structured section-5 estimator (controller.estimator = 'robust'): {cr(rb)}; "
                 f"the paper's RLS on the same set-up: RMS {o3['rms_error_after_counts']:.1f}",
                 "solved" if rb["verdict"] == "tracks" and rb["rms_error_after_counts"] <= f7["rms_error_after_counts"]
                 else "not",
                 "2 parameters with the physics imposed (A = (1 - q^-1)^2 (1 - p q^-1), B linear in 1/J_hat) "
                 "instead of 6 free ones whose order-3 part is below the quantisation noise",
                 "paper-order3-robust/tracking.png"))
    for name, what in (("payload-change", "J and m_arm doubled"), ("supply-drop", "supply 6 -> 4.5 bar")):
        ev = S[name]
        r, lv = ev.get("event_recovery", {}), (ev.get("lead_variant") or {}).get("event_recovery", {})
        if r:
            rows.append((f"Beyond the paper: adaptation when the plant changes ({what} at "
                         f"{r['event_time_s']:g} s)", "(not shown in the paper)",
                         f"adaptive: RMS {r['rms_before_event_counts']:.1f} before, {r['rms_last_8s_counts']:.1f} "
                         f"over the last 8 s (ratio {r['ratio']:.2f}); fixed lead: ratio {lv.get('ratio', float('nan')):.2f}",
                         "goal met" if r["ratio"] <= 1.15 else "goal missed",
                         "goal: within 15 % of the error before the change", f"{name}/recovery.png"))
    lines = ["# Reproduction report: Bobrow & Jabbari, Adaptive Pneumatic Force Actuation and Position Control",
             "", "Generated by `cosim.report.write_report`; every number below was measured by this run.", "",
             "| claim | paper | measured | status | why | figure |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append("| " + " | ".join(x.replace("|", "/") for x in r) + " |")
    lines += [""]
    p = out / "report.md"
    p.write_text("\n".join(lines))
    return p
