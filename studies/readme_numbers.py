"""The README's measured numbers, regenerated from a run (issue 19).

The README paragraphs that state what a run measures (Fig. 5's J_N, the lattice order rule along
the stroke, the verdicts of the paper scenarios, the event scenarios' recovery, the MRAC sweep, the
ripple study's share of the error above 5 Hz) are
generated here and sit in the README between ``<!-- measured:KEY -->`` and ``<!-- /measured:KEY -->``.

::

    python -m studies.readme_numbers results              # print the paragraphs of a `pneumo demo` folder
    python -m studies.readme_numbers results --write README.md
    python -m studies.readme_numbers results --check README.md    # exit 1 if the README disagrees
    python -m studies.readme_numbers --run DIR --check README.md  # run what they need into DIR first

:func:`collect` reads a ``pneumo demo`` folder, :func:`measure` runs what the paragraphs need,
:func:`render` writes the text, :func:`compare` checks a README against fresh paragraphs: the text
between the numbers must be the same, whole numbers (angles, orders, counts of angles) equal, and
decimals within :data:`RTOL` (the closed loop through the 1-count encoder moves one run's numbers
by a few % with 1e-9 perturbations or another CPU's libm).
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
import textwrap
from collections.abc import Mapping
from pathlib import Path
from typing import Any

KEYS = ("fig5-lattice", "order-rule", "verdict", "events", "mrac", "ripple")
#: relative tolerance of a decimal number against a fresh run (ulp-chaotic closed loops)
RTOL = 0.2
#: absolute tolerance of a decimal number (two-decimal ratios near 0)
ATOL = 0.06
#: per paragraph where one trajectory's small numbers move more: the ripple shares (0.0x-0.4 % of
#: the error power) moved by up to 0.15 percentage points between two CPUs with the same libraries
#: (valve overlap 1 %: 0.19 -> 0.04 % at beta 300), so they are compared to 0.3 points
KEY_ATOL = {"ripple": 0.3}
VERDICT_SCENARIOS = ("paper-fig3", "paper-fig5", "paper-fig6", "paper-fig7", "paper-order3", "paper-mrac")
EVENT_SCENARIOS = ("payload-change", "supply-drop")
STUDY_BETAS = tuple(range(100, 1101, 50))


def _summary_numbers(s: Mapping[str, Any]) -> dict:
    c = s["criteria"]
    keep = ("verdict", "rms_error_before_counts", "rms_error_after_counts")
    out = {k: s.get(k) for k in keep}
    out.update({k: c.get(k) for k in ("tracking_ratio", "excursion_ratio", "saturation_fraction", "envelope_growth")})
    out["identification"] = (s.get("identification") or {}).get("verdict")
    for key in ("lattice_J", "lattice_theta", "lattice_equations"):
        if key in (s.get("offline") or {}):
            out[key] = s["offline"][key]
    if "variants" in s:
        out["variants"] = {b: {k: v.get(k) for k in ("lattice_J", "lattice_theta", "lattice_equations")}
                           for b, v in s["variants"].items()}
    return out


def collect(results_dir) -> dict:
    """The numbers of a ``pneumo demo`` folder (``<scenario>/summary.json``, ``study/study.json``,
    ``report/report.json``)."""
    r = Path(results_dir)
    missing = [p for p in [r / n / "summary.json" for n in VERDICT_SCENARIOS]
               + [r / "study" / "study.json", r / "report" / "report.json"] if not p.exists()]
    if missing:
        raise ValueError(f"{results_dir}: not a complete 'pneumo demo' folder ({missing[0]} missing); "
                         "run 'pneumo demo --out DIR' or give --run DIR")
    rep = json.loads((r / "report" / "report.json").read_text())
    if rep.get("quick"):
        raise ValueError(f"{r / 'report'}: a quick-mode report (--quick / PNEUMO_QUICK=1), not the README's "
                         "numbers; run the report without it")
    return {"scenarios": {n: _summary_numbers(json.loads((r / n / "summary.json").read_text()))
                          for n in VERDICT_SCENARIOS},
            "study": json.loads((r / "study" / "study.json").read_text()),
            "events": rep["events"], "mrac": rep["mrac"], "ripple": rep.get("ripple", [])}


def measure(out_dir, progress: bool = False) -> dict:
    """Run what the paragraphs need into ``out_dir`` (no plots) and return :func:`collect`'s dict."""
    from studies.mrac_study import mrac_sweep
    from studies.report import _load, event_measures
    from cosim.runner import run_scenario
    from studies.study import lattice_row

    out = Path(out_dir)
    scen, events = {}, {}
    for name in VERDICT_SCENARIOS + EVENT_SCENARIOS:
        sc = _load(name)
        sc.outputs.plots = False
        s = run_scenario(sc, out / name, progress=progress)
        if name in EVENT_SCENARIOS:
            events[name] = event_measures(name, s, out / name)
        else:
            scen[name] = _summary_numbers(s)
    # the study's lattice columns alone (studies.study.run_study computes them with the same function)
    study = {"floor_ratio": 1.2, "rows": [{"beta_counts": float(b), **lattice_row(float(b))} for b in STUDY_BETAS]}
    from studies.ripple_study import REPORT_CANDIDATES, ripple_study

    return {"scenarios": scen, "study": study, "events": events, "mrac": mrac_sweep(),
            "ripple": ripple_study(REPORT_CANDIDATES)}


# -- text --------------------------------------------------------------------------------------


def _ranges(values) -> str:
    """``100-900, 1000-1050`` for sorted angles on a 50-count grid."""
    vals = sorted(values)
    if not vals:
        return "none"
    step = min((b - a for a, b in zip(vals, vals[1:])), default=0) or 1
    groups, start, prev = [], vals[0], vals[0]
    for v in vals[1:]:
        if v - prev > step:
            groups.append((start, prev))
            start = v
        prev = v
    groups.append((start, prev))
    return ", ".join(f"{a:.0f}" if a == b else f"{a:.0f}-{b:.0f}" for a, b in groups)


def _fig5(n) -> str:
    from studies.study import floor_ratios

    s = n["scenarios"]["paper-fig5"]

    def J(d):
        return {int(k): v for k, v in d["lattice_J"].items()}

    J6, J2 = J(s), J(s["variants"]["200"])
    R6 = floor_ratios(s["lattice_J"], s["lattice_theta"], s["lattice_equations"])
    v2 = s["variants"]["200"]
    R2 = floor_ratios(v2["lattice_J"], v2["lattice_theta"], v2["lattice_equations"])
    return (f"Measured (`pneumo run paper-fig5`): J_N = {' / '.join(f'{J6[m]:.1f}' for m in range(1, 5))} "
            f"(orders 1-4) at beta = 600 and {' / '.join(f'{J2[m]:.1f}' for m in range(1, 5))} at 200: "
            f"order 2 leaves {J6[2] / J6[1]:.3f} of order 1's cost at 600, order 4 gains "
            f"{100 * (J6[3] - J6[4]) / J6[3]:.1f} % on order 3, and order 3 gains less at 200 (J3/J2 = "
            f"{J2[3] / J2[2]:.2f}) than at midstroke ({J6[3] / J6[2]:.2f}). Over the encoder-noise floor (below): "
            f"{' / '.join(f'{R6[m]:.2f}' for m in range(1, 5))} at 600, "
            f"{' / '.join(f'{R2[m]:.2f}' for m in range(1, 5))} at 200.")


def _order_rule(n) -> str:
    rows = [r for r in n["study"]["rows"] if r.get("lattice_order") is not None or r.get("R1") is not None]
    ratio = n["study"].get("floor_ratio", 1.2)
    if not rows:
        return "Measured: no lattice runs in this study."
    betas = [r["beta_counts"] for r in rows]
    picks: dict[int | None, list[float]] = {}
    for r in rows:
        picks.setdefault(r.get("lattice_order"), []).append(r["beta_counts"])
    orders = sorted(int(k[1:]) for k in rows[0] if k[:1] == "R" and k[1:].isdigit())

    def rng(m):
        v = [r[f"R{m}"] for r in rows if r.get(f"R{m}") is not None]
        return min(v), max(v)

    pick_txt = "; ".join(f"order {o} at beta {_ranges(b)}" for o, b in sorted(picks.items(), key=lambda x: -len(x[1])))
    r_txt = "; ".join(f"order {m} {rng(m)[0]:.2f}-{rng(m)[1]:.2f}" for m in orders if m <= 4)
    low = [m for m in orders if m > 4]
    more = [r for r in rows if r.get("lattice_order") == 2 and all(r.get(f"R{m}", math.inf) <= ratio for m in (3, 4))]
    ex = next((r for r in rows if r["beta_counts"] == 200 and r in more), more[0] if more else None)
    o10: dict[int | None, list[float]] = {}
    for r in rows:
        o10.setdefault(r.get("lattice_order_10pct"), []).append(r["beta_counts"])
    o10_txt = "; ".join(f"{o} at {_ranges(b)}" for o, b in sorted(o10.items(), key=lambda x: -len(x[1])))
    txt = (f"Measured along the stroke (`pneumo study linearise`, beta = {min(betas):.0f} to {max(betas):.0f}, "
           f"{len(rows)} angles): the rule picks {pick_txt}. J_N over its floor: {r_txt}")
    if low:
        lo, hi = min(rng(m)[0] for m in low), max(rng(m)[1] for m in low)
        txt += (f"; orders {low[0]}-{low[-1]} fall below their floors ({lo:.3f}-{hi:.2f}: with two sines of "
                "excitation the extra parameters fit the noise)")
    txt += "."
    if more and ex is not None:  # ex: one of more
        txt += (f" Where order 2 is picked, orders 3 and 4 pass the {ratio:g} x test too at {len(more)} of "
                f"{len(picks.get(2, []))} angles (at {ex['beta_counts']:.0f}: {ex['R3']:.2f}, {ex['R4']:.2f}): the "
                "rule picks the smallest order down to the floor; the data do not single out order 2 against 3 or 4.")
    txt += f" The 10 % rule picks {o10_txt}."
    return txt


def _verdict(n) -> str:
    S = n["scenarios"]

    def ident(s):
        return f", identification {s['identification']}" if s.get("identification") else ""

    f6, f7, o3, mr = (S[k] for k in ("paper-fig6", "paper-fig7", "paper-order3", "paper-mrac"))
    parts = [f"fig6 / fig7 `{f6['verdict']}` / `{f7['verdict']}` (RMS ratio {f6['tracking_ratio']:.2f} / "
             f"{f7['tracking_ratio']:.2f}, excursion ratio {f6['excursion_ratio']:.2f} / {f7['excursion_ratio']:.2f}, "
             f"saturation {100 * f6['saturation_fraction']:.1f} / {100 * f7['saturation_fraction']:.1f} %"
             f"{ident(f6)}{ident(f7)})"]
    for name, s in (("paper-order3", o3), ("paper-mrac", mr)):
        parts.append(f"{name} `{s['verdict']}` ({s['tracking_ratio']:.2f} / {s['excursion_ratio']:.2f}{ident(s)})")
    f3, f5 = S["paper-fig3"], S["paper-fig5"]
    parts.append(f"fig3 / fig5 (lead only, judged on envelope growth {f3['envelope_growth']:.2f} / "
                 f"{f5['envelope_growth']:.2f} and saturation {100 * f3['saturation_fraction']:.1f} / "
                 f"{100 * f5['saturation_fraction']:.1f} % alone: bounded, not accurate; RMS error "
                 f"{f3['rms_error_before_counts']:.1f} counts) `{f3['verdict']}` / `{f5['verdict']}`")
    return "Measured on the paper scenarios (`pneumo demo`): " + ", ".join(parts) + "."


def _events(n) -> str:
    out = []
    for name in EVENT_SCENARIOS:
        m = n["events"].get(name)
        if not m:
            continue

        def one(r):
            back = ("not back within its no-event band by the end" if r["time_back_s"] is None
                    else "back within its no-event band")
            return (f"peak |e| after the event {r['peak_after_counts']:.1f} counts ({r['peak_after_no_event_counts']:.1f} "
                    f"without it), {back}, last 8 s RMS {r['rms_ratio_end']:.2f} x its no-event run's")
        a, ld = m["adaptive"], m["lead"]
        out.append(f"`{name}` ({m['what']} at {m['event_time_s']:g} s): adaptive {one(a)}; fixed lead {one(ld)}. "
                   f"The summary's `event_recovery` ratio is {a['summary_ratio']:.2f} for the adaptive loop and "
                   f"{a['summary_ratio_no_event']:.2f} for the same run without the event")
    return "Measured (`pneumo report`, `cosim/recovery.py`): " + ". ".join(out) + "."


def _mrac(n) -> str:
    from studies.mrac_study import MODEL_RATIO_MAX

    mr = n["mrac"]
    fail = [r for r in mr if not r["follows_model"]]
    follow = [r for r in mr if r["follows_model"]]
    lagged = [r for r in follow if r["verdict"] != "tracks"]

    def wns(rs):
        return ", ".join(f"{r['mrac_wn']:g}" for r in rs) or "none"

    txt = ("Measured (`studies.mrac_study.mrac_sweep`, paper-mrac): against its own reference model's output MRAC "
           f"fails (RMS of y - y_m above {MODEL_RATIO_MAX:g} x the lead's error) at wn = {wns(fail)} rad/s")
    if fail:
        txt += f" ({min(r['model_following_ratio'] for r in fail):.1f}-{max(r['model_following_ratio'] for r in fail):.1f} x)"
    txt += f" and follows it at wn = {wns(follow)}"
    if follow:
        txt += f" (at most {max(r['model_following_ratio'] for r in follow):.2f} x)"
    if lagged:
        txt += (f"; against the reference wn = {wns(lagged)} are `{lagged[0]['verdict']}` although they follow their "
                f"model: the model's designed lag y_m - y_d is {min(r['rms_designed_lag_counts'] for r in lagged):.1f}-"
                f"{max(r['rms_designed_lag_counts'] for r in lagged):.1f} counts RMS")
    unstable = sum(r["verdict"] == "unstable" for r in mr)
    slow_fail = bool(fail) and all(r["mrac_wn"] <= 1.0 for r in fail)
    txt += f". {unstable} of {len(mr)} runs are unstable" + (
        ": the paper found only very slow reference models stable; here the slowest are the ones that fail."
        if slow_fail else ".")
    return txt


def _ripple(n) -> str:
    from studies.ripple_study import CANDIDATES

    rip = [r for r in n.get("ripple", []) if "share_above_5Hz" in r]
    by = {(r["scenario"], r["candidate"]): r for r in rip}
    labels = [c for c in dict.fromkeys(r["candidate"] for r in rip)
              if ("paper-fig6", c) in by and ("paper-fig7", c) in by]
    if not labels:
        return "Measured: no ripple study in this run."
    s6 = {c: 100 * by[("paper-fig6", c)]["share_above_5Hz"] for c in labels}
    s7 = {c: 100 * by[("paper-fig7", c)]["share_above_5Hz"] for c in labels}
    parts = "; ".join(f"{c} {s6[c]:.2f} / {s7[c]:.2f} % ({by[('paper-fig7', c)]['rms_after_counts']:.1f})" for c in labels)
    top = max(s7, key=lambda c: s7[c])
    doms = [by[(s, c)]["dominant_hz"] for c in labels for s in ("paper-fig6", "paper-fig7")]
    psd = [r.get("psd_10_45Hz_counts2_per_Hz") for r in rip if r.get("psd_10_45Hz_counts2_per_Hz") is not None]
    Ts = 1.0 / 91.0
    txt = (f"Measured (the report's {len(labels)} plants; `python -m studies.ripple_study` runs all {len(CANDIDATES)}): "
           "share of the error power above 5 Hz after 6 s at beta 300 / 600 (RMS error at 600 in counts): "
           f"{parts}. None lifts the share at 600 above {s7[top]:.2f} % ({top}); the largest bin above "
           f"5 Hz lies at {min(doms):.1f}-{max(doms):.1f} Hz: the tail and odd harmonics of the 1 Hz tracking error")
    if psd:
        txt += (f"; from 10 to 45 Hz the spectra sit at {min(psd):.2e}-{max(psd):.2e} counts^2/Hz, against the "
                f"encoder's truncation noise alone {2 * Ts / 12:.2e} (1/12 count^2 spread to Nyquist)")
    return txt + "."


RENDER = {"fig5-lattice": _fig5, "order-rule": _order_rule, "verdict": _verdict, "events": _events, "mrac": _mrac,
          "ripple": _ripple}


def render(numbers: dict) -> dict:
    """``{key: paragraph}`` (wrapped at 100 columns) for :data:`KEYS`."""
    return {k: textwrap.fill(RENDER[k](numbers), 100, break_on_hyphens=False, break_long_words=False) for k in KEYS}


def _block(key):
    return re.compile(rf"(<!-- measured:{re.escape(key)}\b[^>]*-->)\n(.*?)\n?(<!-- /measured:{re.escape(key)} -->)", re.S)


def readme_paragraphs(text: str) -> dict:
    """``{key: paragraph}`` of the generated blocks of a README."""
    out = {}
    for k in KEYS:
        m = _block(k).search(text)
        if m:
            out[k] = m.group(2)
    return out


def update(text: str, paragraphs: dict) -> str:
    """``text`` with each generated block replaced by ``paragraphs[key]``; a missing block is an error."""
    for k, p in paragraphs.items():
        pat = _block(k)
        if not pat.search(text):
            raise ValueError(f"README has no block <!-- measured:{k} --> ... <!-- /measured:{k} -->")
        text = pat.sub(lambda m: m.group(1) + "\n" + p + "\n" + m.group(3), text, count=1)
    return text


_NUM = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?(?![\w])")


def compare(readme: dict, fresh: dict, rtol: float = RTOL, atol: float = ATOL) -> list[str]:
    """Differences between README paragraphs and fresh ones: ``[]`` when they agree (module doc)."""
    bad = []
    for k in KEYS:
        if k not in readme:
            bad.append(f"{k}: no generated block in the README")
            continue
        a, b = " ".join(readme[k].split()), " ".join(fresh[k].split())
        if _NUM.sub("#", a) != _NUM.sub("#", b):
            bad.append(f"{k}: the text differs:\n  README: {a}\n  run:    {b}")
            continue
        for x, y in zip(_NUM.findall(a), _NUM.findall(b)):
            if "." not in x and "e" not in x.lower():
                ok = x == y
            else:
                ok = abs(float(x) - float(y)) <= KEY_ATOL.get(k, atol) + rtol * abs(float(y))
            if not ok:
                bad.append(f"{k}: README says {x}, the run gives {y}")
    return bad


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m studies.readme_numbers", description=__doc__.split("\n\n")[0])
    p.add_argument("results", nargs="?", help="a 'pneumo demo' output folder")
    p.add_argument("--run", metavar="DIR", help="run what the paragraphs need into DIR instead")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--write", metavar="README.md", help="replace the generated blocks of this file")
    g.add_argument("--check", metavar="README.md", help="exit 1 when this file's blocks disagree with the run")
    a = p.parse_args(argv)
    if bool(a.results) == bool(a.run):
        print("give a results folder or --run DIR (one of them)", file=sys.stderr)
        return 2
    try:
        nums = measure(a.run) if a.run else collect(a.results)
    except ValueError as exc:
        print(exc, file=sys.stderr)
        return 2
    fresh = render(nums)
    if a.write:
        from common.atomic import atomic_write_bytes

        path = Path(a.write)
        atomic_write_bytes(path, update(path.read_text(), fresh).encode())
        print(f"{path}: {len(fresh)} blocks written")
        return 0
    if a.check:
        bad = compare(readme_paragraphs(Path(a.check).read_text()), fresh)
        print("\n".join(bad) if bad else f"{a.check}: the measured paragraphs agree with the run")
        return 1 if bad else 0
    for k, v in fresh.items():
        print(f"<!-- measured:{k} -->\n{v}\n<!-- /measured:{k} -->\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
