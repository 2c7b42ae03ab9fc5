"""Reproduction report: the paper's claims against measured numbers (issues 11, 19).

:func:`write_report` runs the scenarios a claim needs and writes ``DIR/report.md`` with one row per
claim: the paper's statement, the measured number, the status and why, plus ``report.json`` (the
numbers behind the rows, read by :mod:`studies.readme_numbers`), ``mrac_sweep.csv``, ``ripple.csv``
and the figures of the runs (``DIR/<scenario>/``). Every sentence with a number is built from this
run's numbers. Statuses: ``reproduced`` / ``partly`` / ``not``; ``calibrated`` where a model
parameter was chosen to give the number (eq. 10's tau ratio, the size of the gravity offset);
``goal met`` / ``goal missed`` / ``not tested`` for the event scenarios; ``solved`` / ``partly``
for the open problem (tracking *and* a consistent identification verdict when the summary has one).

How the rows judge:

* Fig. 4 under both start-up conventions of the offline RLS (:func:`rls_history`); the cause of
  the wander is stated only where both give the same one;
* the gravity offset on a small ensemble (:func:`gravity_ensemble`): one closed-loop trajectory
  through the 1-count encoder moves by counts with 1e-9 perturbations;
* MRAC against its reference model's output as well as the reference (:mod:`studies.mrac_study`);
* the events by recovery, each controller against its own no-event run (:mod:`cosim.recovery`);
* comparisons of runs of different lengths over equal windows.
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cosim.summary import Summary

from .report_inputs import ReportJobs, ScenarioRun, Series, lattice_J, read_series


def _load(name, **plant_options):
    from cosim.scenario import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario(name)
    sc.plant.options.update(plant_options)
    return sc


def error_spectrum_share(t, e, t_from=6.0, f_cut=5.0, Ts=1 / 91) -> float:
    """Share of the error power (mean removed) above ``f_cut`` Hz after ``t_from`` s (periodogram;
    :func:`studies.ripple_study.spectrum_measures`)."""
    from studies.ripple_study import spectrum_measures

    return spectrum_measures(t, e, Ts, t_from=t_from, f_cut=f_cut)["share_above_5Hz"]


FIG4_RICH = [{"kind": "sine", "amplitude": 90.0, "frequency": 2.0}, {"kind": "sine", "amplitude": 15.0, "frequency": 50.0},
             {"kind": "sine", "amplitude": 25.0, "frequency": 5.3}, {"kind": "sine", "amplitude": 15.0, "frequency": 11.7},
             {"kind": "sine", "amplitude": 10.0, "frequency": 17.9}]


#: start-up conventions of the offline RLS (Fig. 4): regressors zero-filled before the first
#: sample (the pre-windowed start of :func:`controller.identify`) or the first update at sample n,
#: with measured regressors only
STARTUPS = ("zero-filled", "measured")
#: truncated over unquantised wander above which the encoder is named the cause, and below which it
#: is not (the unquantised run of the same experiment wanders about as much)
ENCODER_RATIO_YES, ENCODER_RATIO_NO = 2.0, 1.25


def rls_history(u, y, order: int, forgetting: float, startup: str = "zero-filled", P0: float = 1e6):
    """RLS parameter history (eq. 16-17) of ``(u, y)`` under a start-up convention (:data:`STARTUPS`):
    ``"zero-filled"`` updates from sample 1 with the regressors before the first sample taken as 0
    (:func:`controller.identify`); ``"measured"`` updates from sample ``order`` on, when the regressor
    holds measured values only (rows before it hold the initial estimate)."""
    from controller import identify
    from controller.arma import ArmaRegressor
    from controller.rls import RLS

    if startup == "zero-filled":
        return identify(u, y, order, forgetting=forgetting, P0=P0).theta_history
    if startup != "measured":
        raise ValueError(f"startup must be one of {', '.join(STARTUPS)}, got {startup!r}")
    reg, rls = ArmaRegressor(order), RLS(order, forgetting, P0)
    h = np.empty((len(u), 2 * order))
    for k in range(len(u)):
        if k >= order:
            rls.update(reg.phi, y[k])
        h[k] = rls.theta
        reg.push(y[k], u[k])
    return h


def fig4_wanders(overrides: dict, orders=(2,)) -> dict:
    """Wander of the offline RLS estimates (Fig. 4) of one identification run: ``{(order, startup):
    (truncated, unquantised)}``, the largest std / |mean| of the b_i over the second half, from the
    truncated encoder reading and from the true angle in counts (no quantisation) of the same run,
    under both start-up conventions (:data:`STARTUPS`)."""
    from cosim.api import load_scenario, simulate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the 50 Hz component's Nyquist warning: known, documented
        sc = load_scenario("paper-fig4", overrides)
    df = simulate(sc).to_dataframe()
    df = df[df.t_s >= sc.outputs.identify_start]
    u = df.u_ctrl_V.to_numpy()
    ys = (df.beta_counts.to_numpy(), df.beta_rad.to_numpy() * sc.sensor.counts_per_rev / (2 * math.pi))
    out = {}
    for order in orders:
        for st in STARTUPS:
            w = []
            for y in ys:
                h = rls_history(u - u.mean(), y - y.mean(), order, sc.controller.forgetting, st)
                last = h[len(h) // 2:]
                w.append(max(float(np.std(last[:, order + i]) / abs(np.mean(last[:, order + i])))
                             for i in range(order)))
            out[(order, st)] = (w[0], w[1])
    return out


def fig4_wander(overrides: dict, order: int, startup: str = "zero-filled") -> tuple[float, float]:
    """``(truncated, unquantised)`` wander of :func:`fig4_wanders` for one order and start-up."""
    return fig4_wanders(overrides, (order,))[(order, startup)]


def encoder_label(trunc: float, unq: float) -> str:
    """What one (truncated, unquantised) pair of wanders says about the encoder."""
    r = trunc / unq if unq > 0 else math.inf
    if r > ENCODER_RATIO_YES:
        return "the encoder"
    if r < ENCODER_RATIO_NO:
        return "not the encoder"
    return "unclear"


def _fig4_row() -> tuple:
    """Fig. 4 under both start-up conventions; a conclusion only where both give the same one."""
    cases: tuple[tuple[str, dict, int], ...] = (
        ("the paper's 2 + 50 Hz", {}, 2),
        ("a richer reference (+5.3, 11.7, 17.9 Hz)", {"reference.components": FIG4_RICH}, 2),
        ("a richer reference", {"reference.components": FIG4_RICH}, 4))
    paper = fig4_wanders({}, (2,))
    rich = fig4_wanders({"reference.components": FIG4_RICH}, (2, 4))
    parts, concl = [], []
    for label, ov, order in cases:
        W = paper if not ov else rich
        txt = "; ".join(f"{st} start: truncated {W[(order, st)][0]:.2f} vs unquantised {W[(order, st)][1]:.2f}"
                        for st in STARTUPS)
        parts.append(f"{label}, order {order}: {txt}")
        labels = {st: encoder_label(*W[(order, st)]) for st in STARTUPS}
        if len(set(labels.values())) == 1:
            concl.append(f"{label}, order {order}: {labels[STARTUPS[0]]} (both start-ups)")
        else:
            concl.append(f"{label}, order {order}: depends on the start-up convention ("
                         + ", ".join(f"{labels[st]} with the {st} start" for st in STARTUPS) + ")")
    agree = sum("both start-ups" in c for c in concl)
    return ("Fig. 4: order-2 estimates converge in the identification experiment",
            "the a_i converge, the b_i wander somewhat",
            "largest std over mean of the b_i over the second half: " + " / ".join(parts),
            "partly",
            f"cause of the wander (the encoder when truncated > {ENCODER_RATIO_YES:g} x unquantised, not the "
            f"encoder below {ENCODER_RATIO_NO:g} x): " + "; ".join(concl)
            + f"; {agree} of {len(concl)} conclusions hold under both conventions",
            "paper-fig4/theta_history.png")


def _eq18_row(l6, l2) -> tuple:
    """eq. 18 against the full linearisation at 0.5, 2 and 8 Hz, judged from the numbers."""
    import control

    parts, fit = [], {}
    for lin in (l6, l2):
        d = lin.discrete()
        G, R = d.to_control(), d.reduced.to_control()
        for f in EQ18_FREQS:
            w = [2 * math.pi * f]
            g = complex(np.asarray(control.frequency_response(G, w).complex).ravel()[0])
            r = complex(np.asarray(control.frequency_response(R, w).complex).ravel()[0])
            q = g / r
            ph = math.degrees(math.atan2(q.imag, q.real))
            fit[(lin.trim.beta_counts, f)] = (abs(q), ph)
            parts.append(f"{lin.trim.beta_counts:g} at {f:g} Hz: gain ratio {abs(q):.2f}, {ph:+.0f} deg")
    ok = {f: all(abs(g - 1) <= EQ18_GAIN_TOL and abs(p) <= EQ18_PHASE_TOL
                 for (b, ff), (g, p) in fit.items() if ff == f) for f in EQ18_FREQS}
    good = [f for f in EQ18_FREQS if ok[f]]
    low = [g for (b, f), (g, p) in fit.items() if f == min(EQ18_FREQS)]
    status = "reproduced" if all(ok.values()) else ("partly" if good else "not")
    why = (f"eq. 18 within {100 * EQ18_GAIN_TOL:.0f} % in gain and {EQ18_PHASE_TOL:g} deg in phase at both angles "
           f"at: {', '.join(f'{f:g} Hz' for f in good) or 'none of the frequencies'}; at {min(EQ18_FREQS):g} Hz "
           f"the full plant's gain is {min(low):.2f}-{max(low):.2f} of eq. 18's (viscous friction and chamber "
           "compliance: not a double integrator at low frequency)")
    return ("eq. 18: third-order model (double integrator behind the pressure-loop lag)",
            "the arm behaves as eq. 18 for control design",
            "full linearised plant over eq. 18 (beta at frequency): " + "; ".join(parts), status, why,
            "study/bode.png")


EQ18_FREQS = (0.5, 2.0, 8.0)
EQ18_GAIN_TOL, EQ18_PHASE_TOL = 0.15, 10.0


def _model_rows() -> list[tuple]:
    """eq. 10 (tau against position), eq. 18 (the reduced model against the full linearisation)
    and Fig. 4 (estimates with and without quantisation, under both start-up conventions)."""
    from models import linearize

    l6, l2 = linearize(600), linearize(200)
    ratio = l2.tau / l6.tau
    rows = [("eq. 10: pressure-loop time constant against position",
             "tau at beta = 200 is about 55 % of tau at midstroke",
             f"tau(600) = {l6.tau * 1e3:.2f} ms, tau(200) = {l2.tau * 1e3:.2f} ms, ratio {ratio:.3f}; eq. 10 with the "
             f"model's volumes and valve gain {l6.tau_eq10 * 1e3:.2f} ms vs linearised {l6.tau * 1e3:.2f} ms "
             f"({100 * (l6.tau_eq10 / l6.tau - 1):+.1f} %)",
             "calibrated" if 0.5 <= ratio <= 0.6 else "not",
             "the ratio is a calibration: the cylinder geometry (l2..l5, models/parameters.py) was chosen to give "
             "it; eq. 10 against the linearisation is a prediction", "study/tau.png"),
            _eq18_row(l6, l2), _fig4_row()]
    return rows


def _ripple(out: Path, progress=False, candidates=None) -> list[dict]:
    """The ripple study (:mod:`studies.ripple_study`) on its report candidates (or ``candidates``);
    writes ``ripple_spectra.png`` into ``out`` and returns the rows (``ripple.csv``)."""
    from .ripple_study import REPORT_CANDIDATES, ripple_study, spectra_figure, telling

    rows, series = ripple_study(candidates or REPORT_CANDIDATES, keep_series=True, progress=progress)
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
             for c in ran] + [f"{c}: not run ({(by.get(('paper-fig7', c)) or by.get(('paper-fig6', c)) or {})['error'][:60]})"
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
    top = max(s7, key=lambda c: s7[c])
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


REPORT_SCENARIOS = ("paper-fig3", "paper-fig5", "paper-fig6", "paper-fig7", "paper-order3", "paper-mrac",
                    "paper-order3-robust", "payload-change", "supply-drop")
#: relative perturbations of m_arm of the gravity ensemble (tests/test_paper_scenarios.py uses the same)
ENSEMBLE_REL = (0.0, 1e-9, 1e-6, 1e-4)
#: the quick mode's (``--quick``) ensemble, MRAC reference models [rad/s] and ripple candidates
QUICK_RELS = ENSEMBLE_REL[:2]
QUICK_WNS = (1.0, 8.0)
QUICK_CANDIDATES = ("paper plant", "pressure loop kp / 4")
#: MRAC reference models at most this fast [rad/s] are "very slow" (6x below the 1 Hz reference)
SLOW_WN = 1.0
#: goal of an adaptive controller after an event: RMS over the last 8 s within 15 % of its own
#: no-event run's over the same seconds
EVENT_GOAL = 1.15


_series = read_series  # the former name


def rms_over(t, e, t0: float, t1: float) -> float:
    """RMS of ``e`` over ``t0 <= t < t1``."""
    m = (t >= t0) & (t < t1)
    return float(np.sqrt(np.mean(e[m] ** 2))) if m.any() else math.nan


def _ident(s: dict) -> str:
    """The identification verdict of a summary (or an MRAC sweep row) when it has one (issue 19,
    parts 1-2), as text."""
    ident = s.get("identification") or {}
    if isinstance(ident, str):
        ident = {"verdict": ident}
    v = ident.get("verdict")
    if not v:
        return ""
    why = "; ".join(ident.get("reasons") or [])
    return f"; identification {v}" + (f" ({why})" if why else "")


def _cr(s):
    c = s["criteria"]
    return (f"verdict {s['verdict']}, RMS {s['rms_error_after_counts']:.1f} vs lead "
            f"{s['rms_error_before_counts']:.1f} counts (ratio {c['tracking_ratio']:.2f}), "
            f"excursion ratio {c['excursion_ratio']:.2f}, saturation {100 * c['saturation_fraction']:.1f} %"
            + _ident(s))


def gravity_ensemble(rels=ENSEMBLE_REL, first: dict | None = None) -> dict:
    """Steady offset of paper-fig7 (mean of the error over the last quarter) on a small ensemble:
    ``m_arm`` perturbed by ``rels`` (relative) with gravity, and with ``m_arm = 0`` the inertia ``J``
    perturbed by the same ``rels`` (a relative change of 0 is none: 1e-12 kg added to m_arm = 0 moved
    the trajectory only twice in four runs).
    One trajectory's offset moves by ~2 counts with 1e-9 perturbations (the closed loop through
    the 1-count encoder is chaotic at the ulp level), so the claim is judged on the ensembles.
    ``first``: offsets already measured for the unperturbed member, ``{"gravity": x, "none": y}``."""
    from models.parameters import describe

    from cosim.api import simulate
    from cosim.summary import number

    m0, J0 = describe("m_arm").value, describe("J").value
    out = {}
    for key in ("gravity", "none"):
        offs = []
        for i, rel in enumerate(rels):
            if i == 0 and first and key in first:
                offs.append(float(first[key]))
                continue
            sc = _load("paper-fig7")
            if key == "gravity":
                sc.plant.parameters["m_arm"] = m0 * (1 + rel)
            else:
                sc.plant.parameters.update({"m_arm": 0.0, "J": J0 * (1 + rel)})
            sc.outputs.plots = False
            offs.append(number(simulate(sc).summary["steady_offset_counts"]))
        out[key] = offs
    return out


def _gravity_row(ens: dict, rels=ENSEMBLE_REL) -> tuple:
    g, n = np.array(ens["gravity"]), np.array(ens["none"])
    separated = g.max() < n.min()
    measured = (f"offset over the last quarter, {len(g)} runs each (perturbed by "
                + ", ".join(f"{r:g}" for r in rels) + " relative: m_arm with gravity, J with m_arm = 0): "
                "with gravity mean "
                f"{g.mean():.1f} counts (range {g.min():.1f} .. {g.max():.1f}); m_arm = 0: mean {n.mean():.1f} "
                f"(range {n.min():.1f} .. {n.max():.1f})")
    cause = ("every run with gravity sags further than every run without: the offset is from gravity"
             if separated and g.mean() < 0 else
             "the ranges overlap: one run's offset cannot be told from the no-gravity runs' (the closed loop "
             "moves it by counts with 1e-9 perturbations)")
    return ("Figs. 6-7: steady offset from gravity", "a steady offset remains (gravity)", measured,
            "calibrated" if separated else "partly",
            f"{cause}; its size is a calibration: the arm's balance (l1, l3 small, models/parameters.py) was "
            "chosen so that the offset stays modest", "paper-fig7/tracking.png")


def _harmonic(t, x, f):
    """Amplitude and phase [deg] of the ``f`` Hz component of ``x`` (least squares, mean removed)."""
    A = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t), np.ones_like(t)])
    c = np.linalg.lstsq(A, x, rcond=None)[0]
    return float(math.hypot(c[0], c[1])), float(math.degrees(math.atan2(c[1], c[0])))


def fig3_measures(s: Mapping[str, Any], ser: Series, t_from: float = 1.0) -> dict:
    """Fig. 3's closed loop as a filter: output over reference at each reference frequency."""
    m = ser["t"] >= t_from
    t, y, r = ser["t"][m], ser["y"][m], ser["r"][m]
    comps = [c for c in s["settings"]["reference"]["components"] if c.get("kind") == "sine"]
    out: dict = {"components": []}
    for c in comps:
        ay, py = _harmonic(t, y, c["frequency"])
        ar, pr = _harmonic(t, r, c["frequency"])
        out["components"].append({"frequency_hz": c["frequency"], "reference_counts": ar, "output_counts": ay,
                                  "gain": ay / ar if ar > 0 else math.nan,
                                  "lag_deg": float((pr - py + 180.0) % 360.0 - 180.0)})
    return out


def _fig3_row(s: Mapping[str, Any], ser: Series) -> tuple:
    m = fig3_measures(s, ser)
    c = m["components"]
    slow, fast = c[0], c[-1]
    crit = s["criteria"]
    judged = crit.get("judged_against") or s.get("judged_against")
    if not judged:
        judged = ("a lead-only run has no controller to compare with: it is judged on its error envelope "
                  f"(growth {crit['envelope_growth']:.2f}) and saturation ({100 * crit['saturation_fraction']:.1f} %) "
                  "only, i.e. bounded, not accurate")
    lowpass = fast["gain"] < 0.2 <= slow["gain"]
    near70 = abs(slow["output_counts"] - 70.0) <= 0.15 * 70.0
    measured = (f"{slow['frequency_hz']:g} Hz: output {slow['output_counts']:.1f} counts for a {slow['reference_counts']:.1f} "
                f"count reference (gain {slow['gain']:.2f}, lag {slow['lag_deg']:.0f} deg); {fast['frequency_hz']:g} Hz "
                f"(seen as {abs(91 - fast['frequency_hz']) if fast['frequency_hz'] > 45.5 else fast['frequency_hz']:g} Hz "
                f"at 91 Hz sampling): gain {fast['gain']:.3f}; RMS error {s['rms_error_before_counts']:.1f} counts; "
                f"verdict {s['verdict']}: {judged}")
    return ("Fig. 3: identification experiment with the fixed lead",
            "the loop behaves much like a low-pass filter; output sine about 70 counts",
            measured, "reproduced" if (lowpass and near70) else ("partly" if lowpass else "not"),
            ("low-pass" if lowpass else "not low-pass") + f" (fast gain {fast['gain']:.3f}); the 2 Hz output is "
            f"{slow['output_counts']:.0f} counts against the paper's about 70 ({100 * (slow['output_counts'] / 70 - 1):+.0f} %"
            + (", within 15 %)" if near70 else ", more than 15 % off)"), "paper-fig3/input_output.png")


def _figs67_row(f6: Summary, f7: Summary, s6: Series, s7: Series) -> tuple:
    def eq(s, ser):
        sw = s["settings"]["controller"]["switch_time"]
        start = min(1.0, 0.5 * sw)
        w = sw - start
        t_end = ser["t"][-1] + (ser["t"][1] - ser["t"][0])
        return rms_over(ser["t"], ser["e"], t_end - w, t_end) / rms_over(ser["t"], ser["e"], start, sw), w

    q6, w = eq(f6, s6)
    q7, _ = eq(f7, s7)
    ok = f6["verdict"] == f7["verdict"] == "tracks"
    e6, e7 = f6["criteria"]["excursion_ratio"], f7["criteria"]["excursion_ratio"]
    r6, r7 = f6["criteria"]["tracking_ratio"], f7["criteria"]["tracking_ratio"]
    return ("Figs. 6-7: order-2 adaptive pole placement stable at 300 and 600",
            "stable at both, tracking improved over the lead",
            f"fig6: {_cr(f6)}; fig7: {_cr(f7)}; over equal {w:g} s windows (the lead's last {w:g} s before the "
            f"switch vs the run's last {w:g} s): ratio {q6:.2f} (fig6), {q7:.2f} (fig7)",
            "reproduced" if ok else "not",
            f"{'both track' if ok else 'not both track'}: RMS {r6:.2f} / {r7:.2f} x the lead's, excursions "
            f"{e6:.2f} / {e7:.2f} x the lead's worst (fig6 / fig7)", "paper-fig7/tracking.png")


def _order3_row(o3: Summary) -> tuple:
    c = o3["criteria"]
    bounded = o3["verdict"] in ("degraded", "tracks")
    return ("Order-3 model", "at best marginally stable", _cr(o3),
            "reproduced" if o3["verdict"] in ("degraded", "unstable") else "not",
            f"excursions {c['excursion_ratio']:.1f} x the lead's worst, envelope growth {c['envelope_growth']:.2f} "
            "(last vs third quarter): "
            + ("bounded but far worse than the lead: marginal, not divergent" if bounded else o3["verdict"]),
            "paper-order3/tracking.png")


def _mrac_row(mr: list[dict]) -> tuple:
    txt = "; ".join(
        f"wn {r['mrac_wn']:g}: against y_d {r['verdict']} (ratio {r['tracking_ratio']:.2f}), against y_m "
        f"{r['rms_model_error_after_counts']:.1f} counts ({r['model_following_ratio']:.2f} x the lead's error), "
        f"designed lag y_m - y_d {r['rms_designed_lag_counts']:.1f}, median |zero| {r['zero_abs_median']:.2f} "
        f"({100 * r['time_zero_outside_unit_circle']:.0f} % outside)" + _ident(r) for r in mr)
    slow = [r for r in mr if r["mrac_wn"] <= SLOW_WN]
    fast = [r for r in mr if r["mrac_wn"] > SLOW_WN]
    fail = [r for r in mr if not r["follows_model"]]
    follow = [r for r in mr if r["follows_model"]]
    lagged = [r for r in follow if r["verdict"] != "tracks"]
    unstable = [r for r in mr if r["verdict"] == "unstable"]
    if slow and all(r["follows_model"] for r in slow) and fast and not any(r["follows_model"] for r in fast):
        status = "reproduced"
    elif slow and not any(r["follows_model"] for r in slow) and any(r["follows_model"] for r in fast):
        status = "not"
    else:
        status = "partly"

    def wns(rs):
        return ", ".join(f"{r['mrac_wn']:g}" for r in rs) or "none"

    why = (f"against its own model's output MRAC fails (y - y_m above {1.25:g} x the lead's error) at wn {wns(fail)}"
           + (f" ({min(r['model_following_ratio'] for r in fail):.1f}-{max(r['model_following_ratio'] for r in fail):.1f} x)"
              if fail else "")
           + f" and follows it at wn {wns(follow)}"
           + (f" (at most {max(r['model_following_ratio'] for r in follow):.2f} x)" if follow else "")
           + f"; 'very slow' taken as wn <= {SLOW_WN:g} rad/s. "
           + (f"Against the reference, wn {wns(lagged)} are '{lagged[0]['verdict']}' while following their model: "
              f"the model's designed lag ({min(r['rms_designed_lag_counts'] for r in lagged):.0f}-"
              f"{max(r['rms_designed_lag_counts'] for r in lagged):.0f} counts RMS), not a failure. " if lagged else "")
           + f"{len(unstable)} of {len(mr)} runs unstable; with B- kept no zero is inverted")
    return ("MRAC", "unstable unless the reference model is very slow (unstable zeros suspected)", txt, status, why,
            "mrac_sweep.csv")


def _robust_row(rb: Summary, o3: Summary, f7: Summary, ser: dict[str, Series]) -> tuple:
    sw = rb["settings"]["controller"]["switch_time"]
    t1 = min(s["settings"]["duration"] for s in (rb, o3, f7))
    q = {k: rms_over(ser[k]["t"], ser[k]["e"], sw, t1) for k in ser}
    ident = (rb.get("identification") or {}).get("verdict")
    tracks = rb["verdict"] == "tracks" and q["paper-order3-robust"] <= q["paper-fig7"]
    if tracks and ident == "consistent":
        status, why_id = "solved", "and the identification is consistent"
    elif tracks:
        status = "partly"
        why_id = (f"but the identification is '{ident}'" if ident else
                  "but whether the estimates identify the plant was not judged in this run (no identification verdict)")
    else:
        status, why_id = "not", ""
    est = rb["settings"]["controller"].get("estimator", "rls")
    return ("Beyond the paper: identification through the quantising encoder (the paper's open problem)",
            "the order-3 model from RLS is not adequate for control; the finite encoder resolution is suspected",
            f"order 3 with controller.estimator = '{est}' ({rb['settings']['duration']:g} s): {_cr(rb)}; over the "
            f"same {sw:g}-{t1:g} s window: RMS {q['paper-order3-robust']:.1f} counts against "
            f"{q['paper-order3']:.1f} for the paper's RLS (paper-order3) and {q['paper-fig7']:.1f} for paper-fig7's "
            "order-2 design", status,
            ("tracks at least as well as paper-fig7 over the equal window " if tracks else
             "does not track better than paper-fig7 over the equal window ") + why_id
            + "; tracking alone does not show identification: pole placement on a double integrator is insensitive "
            "to a wrong lag estimate", "paper-order3-robust/tracking.png")


#: the exact-plant cases of the report: the recommended estimator, the former one, paper-fig7's order 2
EXACT_CASES = (("robust", None, 3), ("structured", None, 3), ("rls", None, 3), ("rls", None, 2))


def exact_plant_rows() -> list[dict]:
    """:func:`studies.estimator_study.exact_plant` for :data:`EXACT_CASES` (seed 0): the only place
    where an estimate can be compared with a known truth (section 5's model, exact ZOH)."""
    from studies.estimator_study import exact_plant

    return exact_plant(estimators=EXACT_CASES, seed=0)


def _exact_row(rows: list[dict]) -> tuple:
    """Identification judged against the truth: tau, J_hat and every a_i within 5 % over the last
    10 s (worst recorded sample for tau and J_hat), and tracking against order 2 on the same plant."""
    def pct(x):
        return "n/a" if not math.isfinite(x) else f"{x:+.1f} %"

    rec = next(r for r in rows if r["estimator"] == "robust")
    o2 = next(r for r in rows if r["estimator"] == "rls" and r["order"] == 2)
    parts = []
    for r in rows:
        if r["order"] != 3:
            continue
        parts.append(f"{r['estimator']} (forgetting {r['forgetting']:g}): tau {pct(r['tau_err_pct'])}, J_hat "
                     f"{pct(r['J_err_pct'])}, worst a_i {r['a_err_pct']:.1f} %, at a bound {r['at_bound_pct']:.0f} % "
                     f"of the time, RMS after the switch {r['rms_after']:.1f} counts")
    ok = rec["within_5pct"] and rec["at_bound_pct"] == 0
    status = "solved" if ok else "not"
    why = (("the recommended estimator's tau, J_hat and a_i stay within 5 % of the truth over the last 10 s "
            f"(worst sample: tau {rec['tau_worst_pct']:.1f} %, J_hat {rec['J_worst_pct']:.1f} %)") if ok else
           "the recommended estimator misses the 5 % goal on tau, J_hat or the a_i")
    why += (f"; its order-3 design tracks {'better than' if rec['rms_after'] <= o2['rms_after'] else 'worse than'} "
            f"order-2 RLS on the same plant (RMS {rec['rms_after']:.1f} vs {o2['rms_after']:.1f} counts)")
    return ("Beyond the paper: identification of section 5's model through the 1-count encoder, exact plant",
            "(the paper's open problem)",
            "exact ZOH of counts'' = v / J_hat behind 1/(tau s + 1), 1-count truncating encoder, sine + square "
            "reference, switch at 5 s, 30 s, last 10 s: " + "; ".join(parts), status, why,
            "(studies.estimator_study.exact_plant)")


def _no_event_error(name: str, kind: str) -> dict:
    """The event scenario ``name`` without its events, controller ``kind``: ``t``, ``e``."""
    from cosim.api import simulate

    sc = _load(name)
    sc.events = []
    sc.compare_lead = False
    sc.controller.kind = kind
    sc.outputs.plots = False
    rec = simulate(sc).recorder
    return {"t": rec.column("t_s"), "e": rec.column("beta_counts") - rec.column("ref_counts")}


def _event_what(s: Mapping[str, Any]) -> str:
    from models.parameters import describe

    ev = (s.get("events") or [{}])[0]
    parts = []
    for k, v in (ev.get("set") or {}).items():
        name = k.split(".")[-1]
        try:
            d = describe(name)
            if d.unit == "Pa":
                parts.append(f"{name} {d.value / 1e5:g} -> {v / 1e5:g} bar")
            else:
                parts.append(f"{name} {d.value:g} -> {v:g} {d.unit}")
        except Exception:   # not a plant parameter: name and value only
            parts.append(f"{name} -> {v:g}")
    return ", ".join(parts)


def event_measures(name: str, s: Mapping[str, Any], folder) -> dict:
    """Recovery (:func:`cosim.recovery.recovery`) of both controllers of an event scenario, each
    against its own no-event run, and the summary's old ratio beside its no-event value."""
    from cosim.recovery import recovery

    t_ev = s["events"][0]["applied_at_s"]
    out = {"event_time_s": t_ev, "what": _event_what(s)}
    for label, sub, kind in (("adaptive", Path(folder), s["settings"]["controller"]["kind"]),
                             ("lead", Path(folder) / "lead", "lead")):
        ser = _series(sub)
        base = _no_event_error(name, kind)
        rc = recovery(ser["t"], ser["e"], base["t"], base["e"], t_ev)
        # the summary's ratio (last 8 s over the 8 s before the event) with and without the event
        start = max(s["settings"]["controller"]["switch_time"] if kind != "lead" else 1.0, t_ev - 8.0)
        tb = base["t"]
        t_end = tb[-1] + (tb[1] - tb[0])
        rc["summary_ratio"] = rms_over(ser["t"], ser["e"], t_end - 8.0, t_end) / rms_over(ser["t"], ser["e"], start, t_ev)
        rc["summary_ratio_no_event"] = rms_over(tb, base["e"], t_end - 8.0, t_end) / rms_over(tb, base["e"], start, t_ev)
        out[label] = rc
    return out


def _event_row(name: str, m: dict) -> tuple:
    from cosim.recovery import BAND_TOL

    def txt(r):
        back = "not back by the end" if r["time_back_s"] is None else f"back within it {r['time_back_s']:.2f} s after the event"
        return (f"peak |e| after the event {r['peak_after_counts']:.1f} counts "
                f"(no-event run {r['peak_after_no_event_counts']:.1f}); "
                f"trailing {r['window_s']:g} s RMS up to {r['max_trailing_rms_after_counts']:.1f} against the no-event "
                f"band {r['band_counts']:.1f} (+{100 * BAND_TOL:.0f} %: {r['band_limit_counts']:.1f}), {back}; "
                f"last {r['tail_s']:g} s RMS "
                f"{r['rms_end_counts']:.1f} vs {r['rms_end_no_event_counts']:.1f} without the event (ratio "
                f"{r['rms_ratio_end']:.2f}); summary ratio (last 8 s / 8 s before) {r['summary_ratio']:.2f}, "
                f"without the event {r['summary_ratio_no_event']:.2f}")
    a, ld = m["adaptive"], m["lead"]
    lead_hit = ld["peak_ratio"] > 1.2 or ld["time_back_s"] != 0.0
    goal = a["time_back_s"] is not None and a["rms_ratio_end"] <= EVENT_GOAL
    if not lead_hit:
        status, why = "not tested", "the event does not disturb the fixed lead: it asks for no adaptation"
    else:
        status = "goal met" if goal else "goal missed"
        why = (f"the event disturbs the lead (peak {ld['peak_ratio']:.2f} x its no-event run's); goal: the adaptive "
               f"loop back within its no-event band and within {100 * (EVENT_GOAL - 1):.0f} % of its no-event run "
               "over the last 8 s")
        better = ((a["time_back_s"] is not None) and (ld["time_back_s"] is None or a["time_back_s"] <= ld["time_back_s"]))
        why += "; it recovers faster than the lead" if better else "; it does not recover faster than the lead"
    return (f"Beyond the paper: adaptation when the plant changes ({m['what']} at {m['event_time_s']:g} s)",
            "(not shown in the paper)", f"adaptive: {txt(a)}. fixed lead: {txt(ld)}", status, why,
            f"{name}/recovery.png")


def _strict(obj):
    """``obj`` with NaN and infinities as ``None`` (strict JSON) and numpy scalars as Python's."""
    if isinstance(obj, dict):
        return {str(k): _strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_strict(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def report_jobs(out_dir, progress: bool = False, quick: bool = False) -> dict:
    """The report's computations that need no run of the built-in scenarios, as
    ``{key: (function, args, kwargs)}`` (module-level functions, so that ``pneumo demo`` can run
    them in worker processes while the scenarios run); :func:`write_report` takes their results."""
    from .mrac_study import mrac_sweep
    from .ripple_study import REPORT_CANDIDATES

    out = Path(out_dir)
    return {"gravity": (gravity_ensemble, (QUICK_RELS if quick else ENSEMBLE_REL,), {}),
            "mrac": (mrac_sweep, (QUICK_WNS,) if quick else (), {"out_dir": out}),
            "ripple": (_ripple, (out,), {"candidates": QUICK_CANDIDATES if quick else REPORT_CANDIDATES}),
            "exact": (exact_plant_rows, (), {})}


def write_report(out_dir, progress: bool = False, runs_dir=None, steps: bool = False,
                 done: dict | None = None, quick: bool = False) -> Path:
    """Run what the claims need into ``out_dir`` and write ``report.md`` (and ``report.json``, the
    numbers behind it: :mod:`studies.readme_numbers` reads them); returns the path of ``report.md``.

    ``runs_dir``: a folder holding runs of the built-in scenarios (``<name>/summary.json`` and
    ``results.csv``, as ``pneumo demo`` writes them); those are read instead of run again.
    ``progress``: progress bars of the runs; ``steps``: one line per step on stderr
    (:class:`studies.steps.Steps`); ``done``: results of :func:`report_jobs` computed already (by
    key), the others are computed here.
    ``quick``: a smoke test (``--quick`` / ``PNEUMO_QUICK=1``, used by
    tests/test_readme.py): ensemble, MRAC sweep and ripple study reduced to :data:`QUICK_RELS`,
    :data:`QUICK_WNS`, :data:`QUICK_CANDIDATES`; the report says so in its first lines.
    """

    from common.atomic import atomic_write_bytes, atomic_write_csv, atomic_write_json
    from cosim.runner import run_scenario

    from .steps import Steps

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    step = Steps("report", len(REPORT_SCENARIOS) + 5, enabled=steps)
    runs: dict[str, ScenarioRun] = {}
    for name in REPORT_SCENARIOS:
        prev = Path(runs_dir) / name if runs_dir is not None else None
        if prev is not None and (prev / "summary.json").exists() and (prev / "results.csv").exists():
            step(f"{name}: read from {prev}")
            runs[name] = ScenarioRun.read(name, prev)
        else:
            step(f"running {name}")
            runs[name] = ScenarioRun(name, run_scenario(_load(name), out / name, progress=progress), out / name)
    S = {name: run.summary for name, run in runs.items()}
    ser: dict[str, Series] = {k: runs[k].series() for k in ("paper-fig3", "paper-fig6", "paper-fig7", "paper-order3",
                                                          "paper-order3-robust")}
    got = dict(done or {})
    rels = QUICK_RELS if quick else ENSEMBLE_REL
    labels = {"gravity": f"gravity ensemble: paper-fig7 with and without m_arm, {len(rels)} runs each",
              "mrac": "MRAC sweep over the reference model's wn",
              "ripple": "ripple study: rig dynamics x paper-fig6 and paper-fig7",
              "exact": "identification on the exact section-5 plant (the estimators against a known truth)"}
    for key, (fn, args, kwargs) in report_jobs(out, progress, quick).items():
        step(labels[key] + (" (computed in a worker)" if key in got else ""))
        if key not in got:
            got[key] = fn(*args, **kwargs)
    jobs = ReportJobs(**got)
    ens, mr, rip, exact = jobs.gravity, jobs.mrac, jobs.ripple, jobs.exact
    atomic_write_csv(out / "ripple.csv", rip, sorted({k for r in rip for k in r}))

    fig5 = runs["paper-fig5"]
    J6, J2 = lattice_J(fig5.lattice()), lattice_J(fig5.lattice(variant=200))
    r6, r2 = J6[3] / J6[2], J2[3] / J2[2]
    f6, f7, o3 = S["paper-fig6"], S["paper-fig7"], S["paper-order3"]
    fig5_ok = J6[2] < 0.05 * J6[1] and J6[3] - J6[4] < 0.01 * (J6[1] - J6[2]) and r2 > r6
    from studies.study import floor_order, floor_ratios

    def floor_txt(d):
        if "lattice_theta" not in d:
            return "n/a"
        J, th, n_eq = d["lattice_J"], d["lattice_theta"], d["lattice_equations"]
        R = floor_ratios(J, th, n_eq)
        ratio = 1.2
        passing = [m for m in sorted(R) if R[m] <= ratio and m <= 4]
        return (f"order {floor_order(J, th, n_eq)} (J_N over the encoder-noise floor, orders 1-4: "
                + " / ".join(f"{R[m]:.2f}" for m in sorted(R) if m <= 4)
                + f"; orders within {ratio:g} x: {', '.join(map(str, passing)) or 'none'})")
    rows = [_fig3_row(S["paper-fig3"], ser["paper-fig3"])]
    rows.append(("Fig. 5: J_N against order",
                 "order 2 far better than 1, little from 3 to 4; less gained by order 3 at beta = 200",
                 "covariance window k = 6..299: 600: " + " / ".join(f"{J6[m]:.1f}" for m in range(1, 5))
                 + "; 200: " + " / ".join(f"{J2[m]:.1f}" for m in range(1, 5))
                 + f"; J3/J2 = {r6:.2f} (600), {r2:.2f} (200); noise-floor rule (studies/study.py): 600 "
                 + floor_txt(fig5.lattice()) + ", 200 " + floor_txt(fig5.lattice(variant=200)),
                 "reproduced" if fig5_ok else "partly",
                 f"J2 = {J6[2] / J6[1]:.3f} x J1 at 600, J3 - J4 = {(J6[3] - J6[4]) / (J6[1] - J6[2]):.4f} x (J1 - J2), "
                 f"J3/J2 {'larger' if r2 > r6 else 'not larger'} at 200: the pattern is in the plant model once J_N is "
                 "summed over measured regressors only; the floor rule picks the smallest order within 1.2 x its "
                 "floor, and the orders listed pass too", "paper-fig5/lattice_orders.png"))
    rows.append(_figs67_row(f6, f7, ser["paper-fig6"], ser["paper-fig7"]))
    rows.append(_gravity_row(ens, rels))
    rows.append(_order3_row(o3))
    rows.append(_mrac_row(mr))
    rows.append(_ripple_row(rip))
    step("linearisation and the Fig. 4 estimates with and without quantisation")
    model = _model_rows()      # eq. 10, eq. 18, Fig. 4: in the paper's order, Fig. 3 before Fig. 4
    rows = model[:2] + rows[:1] + model[2:] + rows[1:]
    rows.append(_robust_row(S["paper-order3-robust"], o3, f7,
                            {k: ser[k] for k in ("paper-order3-robust", "paper-order3", "paper-fig7")}))
    rows.append(_exact_row(exact))
    events = {}
    for name in ("payload-change", "supply-drop"):
        if S[name].get("events"):
            events[name] = event_measures(name, S[name], runs[name].folder)
            rows.append(_event_row(name, events[name]))
    lines = ["# Reproduction report: Bobrow & Jabbari, Adaptive Pneumatic Force Actuation and Position Control",
             "", "Generated by `studies.report.write_report`; every number below was measured by this run. "
             "Status `calibrated`: a model parameter was chosen to give the number, so agreement is by "
             "construction. Where one closed-loop trajectory decides (it moves by a few % with 1e-9 "
             f"perturbations), a {len(rels)}-run ensemble is used and its mean and range are given.", "",
             *(["**Quick mode** (`--quick` / `PNEUMO_QUICK=1`, a smoke test): the ensemble, the MRAC sweep "
                "and the ripple study are reduced; the rows on them are not the report's.", ""] if quick else []),
             "| claim | paper | measured | status | why | figure |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append("| " + " | ".join(x.replace("|", "/") for x in r) + " |")
    lines += [""]
    fig3 = fig3_measures(S["paper-fig3"], ser["paper-fig3"])
    atomic_write_json(out / "report.json", _strict({
        "rows": [dict(zip(("claim", "paper", "measured", "status", "why", "figure"), r)) for r in rows],
        "quick": quick, "gravity_ensemble": ens, "exact_plant": exact, "mrac": mr, "events": events, "fig3": fig3, "ripple": rip,
        "equal_window_rms": {k: rms_over(ser[k]["t"], ser[k]["e"], 5.0, 20.0) for k in
                             ("paper-order3-robust", "paper-order3", "paper-fig7")}}))
    p = out / "report.md"
    atomic_write_bytes(p, "\n".join(lines).encode())
    step.done(f"{p} written")
    return p
