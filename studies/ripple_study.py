"""Which unmodelled dynamics of a real rig give the paper's midstroke ripple (Fig. 7)?

Bobrow & Jabbari see a high-frequency component in the tracking error of the adaptive order-2
pole placement at midstroke (beta = 600 counts, Fig. 7) and read it as a sign that "a higher-order
system and compensator should be used". The paper plant does not show it. This study adds, one at a
time, the dynamics a real rig has and the paper model leaves out, each a plant option that is off
by default (models/parameters.py):

* valve dead band: a spool overlap (``valve_underlap < 0``), no leakage;
* static (Stribeck) friction: ``friction_static_ratio`` > 1 at ``friction_stribeck_velocity``;
* connecting tubes: the line volume as extra dead volume (``x_dead_a``, ``x_dead_b``);
* spool dynamics of first and second order at the 30 Hz the paper quotes (``spool_order``);
* a slower analog pressure loop (``analog.kp`` / 2 and / 4, so ``tau`` x 2 and x 4): ``tau`` is
  largest at midstroke (eq. 10), and the order-2 model leaves the pressure loop's lag out, so a
  lag large enough to matter would matter first at 600;

runs paper-fig6 (beta = 300) and paper-fig7 (beta = 600) with each, at the scenarios' full duration
and the project's default rates and tolerances, and measures the error spectrum after 6 s: the share
of the error power above 5 Hz, the dominant frequency above 5 Hz and its share, the RMS.

The controller is the same for every candidate of a scenario: the initial lead is designed once,
on the paper plant (as the authors designed theirs from a model that knew nothing of the rig's
dead band or friction peak), and pinned (``controller.lead.K, z0, p0``); only the plant changes.

``python -m studies.ripple_study --out DIR`` writes ``DIR/ripple.csv`` and ``DIR/ripple_spectra.png``.
"""
from __future__ import annotations

import argparse
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from common.atomic import atomic_write_csv

SCENARIOS = ("paper-fig6", "paper-fig7")
T_FROM = 6.0     # s: after the adaptation has settled (the switch is at 5 s)
F_CUT = 5.0      # Hz: "high frequency" against the 1 Hz reference


@dataclass(frozen=True)
class Candidate:
    """One plant setting: a label, what it varies (``kind``, ``value``) and the overrides."""

    label: str
    kind: str
    value: float
    parameters: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    #: scenario overrides (dotted keys), e.g. the analog loop's gain
    scenario: dict = field(default_factory=dict)


#: The candidate settings. Magnitudes for a small-bore rig of the paper's kind (see the sources of
#: the parameters): overlap 1-2 % of opening (0.1-0.2 V of the 10 V input); static friction 1.5-2x
#: Coulomb; tubes of 4 mm bore, 0.3 and 0.6 m long per chamber (about 3.8 and 7.5 cm3, i.e. 5 and
#: 10 mm of the 32 mm piston's stroke as dead length) against 1 mm for a valve on the cylinder.
def _default_kp() -> float:
    from models.parameters import describe

    return float(describe("kp").value)


_KP = _default_kp()

CANDIDATES: tuple[Candidate, ...] = (
    Candidate("paper plant", "none", 0.0),
    Candidate("spool 1st order 30 Hz", "spool_order", 1, options={"spool_order": 1}),
    Candidate("spool 2nd order 30 Hz", "spool_order", 2, options={"spool_order": 2}),
    Candidate("valve lap 0 (critical)", "valve_underlap", 0.0, {"valve_underlap": 0.0}),
    Candidate("valve overlap 1 %", "valve_underlap", -0.01, {"valve_underlap": -0.01}),
    Candidate("valve overlap 2 %", "valve_underlap", -0.02, {"valve_underlap": -0.02}),
    Candidate("Stribeck static 1.5 x Coulomb", "friction_static_ratio", 1.5, {"friction_static_ratio": 1.5}),
    Candidate("Stribeck static 2 x Coulomb", "friction_static_ratio", 2.0, {"friction_static_ratio": 2.0}),
    # a stress case: a cylinder with 10 N Coulomb friction (5x the paper plant's), 2x static, and a
    # sharp Coulomb step (tanh scale 2 mm/s instead of 20) so that the Stribeck peak is not smoothed away
    Candidate("Stribeck 2 x, 10 N Coulomb, sharp", "friction_static_ratio", 2.0,
              {"friction_static_ratio": 2.0, "friction_coulomb": 10.0, "friction_v_s": 0.002}),
    Candidate("tube dead volume 5 mm", "x_dead", 0.005, {"x_dead_a": 0.005, "x_dead_b": 0.005}),
    Candidate("tube dead volume 10 mm", "x_dead", 0.010, {"x_dead_a": 0.010, "x_dead_b": 0.010}),
    Candidate("pressure loop kp / 2", "kp_factor", 0.5, scenario={"analog.kp": 0.5 * _KP}),
    Candidate("pressure loop kp / 4", "kp_factor", 0.25, scenario={"analog.kp": 0.25 * _KP}),
)

#: The candidates the reproduction report runs (every kind once, at its largest value).
REPORT_CANDIDATES = ("paper plant", "spool 1st order 30 Hz", "valve overlap 1 %", "valve overlap 2 %",
                     "Stribeck static 2 x Coulomb", "Stribeck 2 x, 10 N Coulomb, sharp", "tube dead volume 10 mm",
                     "pressure loop kp / 4")


def spectrum(t, e, Ts, t_from=T_FROM):
    """Periodogram ``(f, P)`` of the error (mean removed) after ``t_from`` s."""
    x = np.asarray(e, float)[np.asarray(t) >= t_from]
    x = x - x.mean()
    return np.fft.rfftfreq(x.size, Ts), np.abs(np.fft.rfft(x)) ** 2


def spectrum_measures(t, e, Ts, t_from=T_FROM, f_cut=F_CUT) -> dict:
    """Share of the error power above ``f_cut``; the dominant frequency above it and the share of
    the total power in its peak (the bin and its two neighbours); RMS after ``t_from``."""
    f, P = spectrum(t, e, Ts, t_from)
    x = np.asarray(e, float)[np.asarray(t) >= t_from]
    tot = P.sum()
    hi = np.flatnonzero(f > f_cut)
    if tot <= 0 or hi.size == 0:
        return {"share_above_5Hz": math.nan, "dominant_hz": math.nan, "dominant_share": math.nan,
                "rms_after_counts": float(np.sqrt(np.mean(x ** 2))) if x.size else math.nan}
    k = int(hi[np.argmax(P[hi])])
    peak = P[max(k - 1, hi[0]):k + 2].sum()
    # one-sided power spectral density over 10..45 Hz [counts^2/Hz], against the truncation noise's
    # 1/12 count^2 spread evenly up to Nyquist (2 Ts / 12)
    band = (f > 10.0) & (f < 45.0)
    psd = float(np.mean(2.0 * Ts * P[band] / x.size)) if band.any() else math.nan
    return {"share_above_5Hz": float(P[hi].sum() / tot), "dominant_hz": float(f[k]),
            "dominant_share": float(peak / tot), "rms_after_counts": float(np.sqrt(np.mean(x ** 2))),
            "psd_10_45Hz_counts2_per_Hz": psd}


def _scenario(name, overrides=None):
    from cosim.api import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_scenario(name, overrides or {})


def _nominal_lead(name, overrides) -> dict:
    """The initial lead of scenario ``name`` designed on the paper plant (K, z0, p0)."""
    from cosim.controllers import make_lead
    from cosim.result import Design
    from models.parameters import ParameterSet

    sc = _scenario(name, overrides)
    params = ParameterSet.paper().with_overrides(sc.plant.parameters, **sc.plant.options)
    design = Design()
    make_lead(sc, params, design)  # as Master.setup designs it, without opening the plant
    return dict(design["lead"])


def run_candidate(name: str, cand: Candidate, lead: dict | None = None, overrides: dict | None = None):
    """One run of scenario ``name`` with the plant of ``cand``; returns ``(row, t, e, Ts)``
    (``t``, ``e`` None when the run could not be set up)."""
    from cosim.master import Master
    from cosim.summary import verdict

    ov = dict(overrides or {})
    ov.update(cand.scenario)
    if lead is not None:
        ov.update({f"controller.lead.{k}": float(lead[k]) for k in ("K", "z0", "p0")})
    sc = _scenario(name, ov)
    sc.plant.parameters.update(cand.parameters)
    sc.plant.options.update(cand.options)
    row = {"scenario": name, "nominal": sc.reference.nominal, "candidate": cand.label, "kind": cand.kind,
           "value": cand.value}
    try:
        res = Master(sc).setup().run()
    except Exception as exc:  # noqa: BLE001 - a candidate that cannot be built or trimmed is reported
        row.update({"status": "error", "verdict": "not run", "error": str(exc)[:200]})
        return row, None, None, sc.Ts
    rec = res.recorder
    t = rec.column("t_s")
    e = rec.column("beta_counts") - rec.column("ref_counts")
    sw = sc.controller.switch_time
    v, _ = verdict(res.status, t, e, rec.column("u_ctrl_V"), sw, sc.controller.u_limit)
    row.update({"status": res.status, "verdict": v, **spectrum_measures(t, e, sc.Ts)})
    return row, t, e, sc.Ts


def ripple_study(candidates=None, scenarios=SCENARIOS, overrides: dict | None = None, keep_series=False,
                 progress=False):
    """Run every scenario with every candidate (default: all of :data:`CANDIDATES`; names or
    :class:`Candidate` objects). Returns the rows; with ``keep_series`` also a dict
    ``(scenario, label) -> (t, e, Ts)`` for the spectra."""
    by_label = {c.label: c for c in CANDIDATES}
    cands = [by_label[c] if isinstance(c, str) else c for c in (candidates or CANDIDATES)]
    rows, series = [], {}
    for name in scenarios:
        lead = _nominal_lead(name, overrides)
        for c in cands:
            row, t, e, Ts = run_candidate(name, c, lead, overrides)
            rows.append(row)
            if t is not None:
                series[(name, c.label)] = (t, e, Ts)
            if progress:
                print(f"{name} {c.label}: {row.get('share_above_5Hz', math.nan) * 100:.2f} % above 5 Hz, "
                      f"peak {row.get('dominant_hz', math.nan):.1f} Hz", flush=True)
    return (rows, series) if keep_series else rows


def telling(rows) -> list[str]:
    """The candidates worth a figure: the paper plant, the largest share above 5 Hz at midstroke and
    the largest midstroke-over-300 ratio of that share."""
    by = {(r["scenario"], r["candidate"]): r for r in rows if "share_above_5Hz" in r}
    labels = [r["candidate"] for r in rows if r["scenario"] == "paper-fig7" and "share_above_5Hz" in r]
    if not labels:
        return []
    out = [labels[0]]
    s7 = {c: by[("paper-fig7", c)]["share_above_5Hz"] for c in labels}
    out.append(max(s7, key=lambda c: s7[c]))
    ratio = {c: s7[c] / max(by[("paper-fig6", c)]["share_above_5Hz"], 1e-12)
             for c in labels if ("paper-fig6", c) in by}
    if ratio:
        out.append(max(ratio, key=lambda c: ratio[c]))
    return list(dict.fromkeys(out))


def spectra_figure(series, labels, path) -> Path | None:
    """Error PSD (Welch) after 6 s at beta = 300 and 600 for ``labels``; saved atomically."""
    from matplotlib.figure import Figure
    from scipy.signal import welch

    from common.atomic import save_figure

    labels = [c for c in labels if ("paper-fig6", c) in series or ("paper-fig7", c) in series]
    if not labels:
        return None
    fig = Figure(figsize=(8, 2.8 * len(labels)), layout="constrained")
    axes = fig.subplots(len(labels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, c in zip(axes, labels):
        for name, beta, style in (("paper-fig6", 300, "C0"), ("paper-fig7", 600, "C3")):
            if (name, c) not in series:
                continue
            t, e, Ts = series[(name, c)]
            x = np.asarray(e, float)[np.asarray(t) >= T_FROM]
            f, P = welch(x - x.mean(), fs=1.0 / Ts, nperseg=min(512, x.size))
            ax.semilogy(f, P, style, label=f"beta = {beta} counts ({name})")
        ax.axvline(F_CUT, color="0.5", ls=":", lw=1)
        ax.set_title(c, fontsize=10)
        ax.set_ylabel("PSD [counts$^2$/Hz]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1].set_xlabel("frequency [Hz]  (tracking error after 6 s; dotted: 5 Hz)")
    path = Path(path)
    save_figure(fig, path)
    return path


def write_csv(rows, path) -> Path:
    keys = ["scenario", "nominal", "candidate", "kind", "value", "status", "verdict", "share_above_5Hz",
            "dominant_hz", "dominant_share", "rms_after_counts", "psd_10_45Hz_counts2_per_Hz", "error"]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_csv(path, rows, keys, extrasaction="ignore")


def write_study(out_dir, candidates=None, overrides=None, progress=False):
    """Run the study and write ``ripple.csv`` and ``ripple_spectra.png`` into ``out_dir``;
    returns the rows."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows, series = ripple_study(candidates, overrides=overrides, keep_series=True, progress=progress)
    write_csv(rows, out / "ripple.csv")
    spectra_figure(series, telling(rows), out / "ripple_spectra.png")
    return rows


def format_table(rows) -> str:
    lines = [f"{'candidate':36s} {'scenario':11s} {'>5 Hz %':>8s} {'peak Hz':>8s} {'peak %':>7s} {'RMS':>6s}  verdict"]
    for r in rows:
        if "share_above_5Hz" not in r:
            lines.append(f"{r['candidate']:36s} {r['scenario']:11s} not run: {r.get('error', '')[:60]}")
            continue
        lines.append(f"{r['candidate']:36s} {r['scenario']:11s} {100 * r['share_above_5Hz']:8.3f} "
                     f"{r['dominant_hz']:8.2f} {100 * r['dominant_share']:7.3f} {r['rms_after_counts']:6.2f}  "
                     f"{r['verdict']}")
    return "\n".join(lines)


def main(argv=None) -> int:
    from common.helpformat import HelpFormatter

    ap = argparse.ArgumentParser(prog="python -m studies.ripple_study", formatter_class=HelpFormatter,
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="output folder (ripple.csv, ripple_spectra.png)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    a = ap.parse_args(argv)
    rows = write_study(a.out, progress=not a.quiet)
    print(format_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
