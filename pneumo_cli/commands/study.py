"""``pneumo study linearise --from 100 --to 1100 --step 50 --out DIR``."""
from __future__ import annotations

import math


#: most angles of one study
MAX_ANGLES = 500


def register(sub) -> None:
    p = sub.add_parser("study", help="studies along the stroke (linearise) and the reproduction report (paper)",
                       description="Studies: 'linearise' repeats the linearisation (and the identification "
                                   "experiment) along the stroke; 'paper' writes the reproduction report.")
    ss = p.add_subparsers(dest="study", metavar="STUDY")
    q = ss.add_parser("linearise", aliases=["linearize"],
                      help="tau, poles/zeros, Bode and lattice-chosen order against beta",
                      description="Linearise the built-in plant at every angle from --from to --to: the pressure "
                                  "loop's time constant tau against eq. 10, poles and zeros, Bode plots, the "
                                  "margins of the midstroke lead, and (unless --no-lattice) the model order the "
                                  "co-simulated identification data support. With --plant FILE.toml: linearise "
                                  "that FMU over --vary. Writes study.csv and PNGs to --out; about 1-2 s per "
                                  "angle with the lattice runs.")
    q.add_argument("--from", dest="start", type=float, default=100.0, help="first angle [counts]")
    q.add_argument("--to", dest="stop", type=float, default=1100.0, help="last angle [counts]")
    q.add_argument("--step", type=float, default=50.0, help="angle step [counts]")
    q.add_argument("--params", metavar="FILE", help="TOML parameter file ([parameters], [options]); default: the paper's set")
    q.add_argument("--no-lattice", action="store_true", help="skip the co-simulated identification runs")
    q.add_argument("--threshold", type=float, default=0.1, metavar="R",
                   help="relative order rule (lattice_order_10pct): least relative J_N improvement of one more order")
    q.add_argument("--floor-ratio", type=float, default=1.2, metavar="R",
                   help="noise-floor order rule (lattice_order): J_N at most this times the encoder's "
                        "quantisation floor n_eq/12*sum(a_i^2)")
    q.add_argument("--plant", default="builtin", metavar="builtin|casadi|FILE.toml",
                   help="plant for identification (builtin, casadi), or a TOML file with a [plant] table: "
                        "linearise that FMU over --vary instead")
    q.add_argument("--vary", nargs="+", metavar="NAME FROM:TO:STEP",
                   help="with --plant FILE.toml: the start value or parameter to vary, as NAME FROM:TO:STEP "
                        "or NAME=FROM:TO:STEP (a negative FROM is fine in both)")
    # argparse takes "-1:0:0.5" for an option; a range with a negative start is a value here
    import re

    if hasattr(q, "_negative_number_matcher"):
        q._negative_number_matcher = re.compile(r"^-\d+$|^-\d*\.\d+$|^-[0-9.eE+-]*:[0-9.eE:+-]*$")
    q.add_argument("--trim", action="store_true", help="with --plant FILE.toml: linearise at a steady state")
    q.add_argument("--rate", type=float, metavar="HZ", help="with --plant FILE.toml: controller rate [Hz] (default 91)")
    q.add_argument("--kp", type=float, help="with --plant FILE.toml: analog pressure-loop gain [V/Pa]")
    q.add_argument("--dp-gain", type=float, help="with --plant FILE.toml: pressure command per D/A volt [Pa/V]")
    q.add_argument("--out", help="output folder (required; with --plant FILE.toml default study-NAME)")
    q.set_defaults(func=run)
    r = ss.add_parser("paper", help="the reproduction report: one row per claim of the paper (DIR/report.md)",
                      description="Run what the paper's claims need and write DIR/report.md, one row per "
                                  "claim (studies/report.py); the same as 'pneumo report'. Takes minutes; each "
                                  "step is announced on stderr.")
    r.add_argument("--out", required=True, help="output folder (report.md, the runs and figures)")
    from pneumo_cli.commands.report import add_quick

    add_quick(r)
    r.set_defaults(func=_run_paper)
    p.set_defaults(func=lambda a: (_ for _ in ()).throw(
        ValueError("give a study: 'pneumo study linearise ...' or 'pneumo study paper --out DIR'")))


def _run_paper(args) -> int:
    from pneumo_cli.commands.report import run as report

    return report(args)


def _vary_args(vary) -> tuple[str, str]:
    """``["tau", "0.01:0.03:0.01"]`` or ``["tau=0.01:0.03:0.01"]`` -> ``("tau", "0.01:0.03:0.01")``."""
    if len(vary) == 1 and "=" in vary[0]:
        name, rng = vary[0].split("=", 1)
        return name.strip(), rng.strip()
    if len(vary) != 2:
        raise ValueError(f"--vary {' '.join(vary)}: give NAME FROM:TO:STEP or NAME=FROM:TO:STEP "
                         "(e.g. --vary tau 0.01:0.03:0.01 or --vary x0=-1:0:0.5)")
    return vary[0], vary[1]


def _run_fmu(args) -> int:
    from studies.fmu_study import load_plant_file, parse_values, run_fmu_study

    if not args.vary:
        raise ValueError("--plant FILE.toml needs --vary NAME FROM:TO:STEP (a start value or parameter of the FMU)")
    for flag, val in (("--rate", args.rate), ("--kp", args.kp), ("--dp-gain", args.dp_gain)):
        if val is not None and not (0 < val < float("inf")):
            raise ValueError(f"{flag} must be a finite number > 0")
    name, rng = _vary_args(args.vary)
    values = parse_values(rng)
    pf = load_plant_file(args.plant)
    out = args.out or f"study-{name}"
    s = run_fmu_study(pf, name, values, out, trim=args.trim, kp=args.kp, dp_gain=args.dp_gain,
                      Ts=1.0 / args.rate if args.rate else None, progress=True)
    print(f"{name:>14} {'max Re(pole)':>13} {'DC gain':>12} {'|z| max':>9}")
    for r in s["rows"]:
        dc = r["dc_gain_beta"]
        # None: no poles (a static plant), no input, or an integrating plant (inf)
        pr, pz = r["max_pole_real"], r["max_pole_abs_discrete"]
        dct = "n/a" if dc is None and not s.get("has_input", True) else ("inf" if dc is None else f"{dc:.5g}")
        print(f"{r[name]:14.6g} {'n/a' if pr is None else f'{pr:.5g}':>13} {dct:>12} "
              f"{'n/a' if pz is None else f'{pz:.5f}':>9}")
    print(f"loop: {s['loop']}")
    print(f"study written to {out} (poles.png, study.csv, study.json)")
    return 0


def run(args) -> int:

    if args.plant not in ("builtin", "casadi"):
        return _run_fmu(args)
    for flag, val in (("--vary", args.vary), ("--trim", args.trim or None), ("--rate", args.rate),
                      ("--kp", args.kp), ("--dp-gain", args.dp_gain)):
        if val is not None:
            raise ValueError(f"{flag} needs --plant FILE.toml")
    if not args.out:
        raise ValueError("the following argument is required: --out")

    from studies.study import run_study
    from models.parameters import ParameterSet

    from pneumo_cli.commands.linearize import angle_range

    if not (0 < args.threshold < 1):
        raise ValueError("--threshold must lie in (0, 1)")
    if not (math.isfinite(args.floor_ratio) and args.floor_ratio > 0):
        raise ValueError(f"--floor-ratio {args.floor_ratio}: give a number > 0 (1.2: within 20 % of the floor)")
    # every angle is a trim, a linearisation and (unless --no-lattice) a co-simulated run
    betas = angle_range(args.start, args.stop, args.step, "--from/--to/--step", limit=MAX_ANGLES)
    params = ParameterSet.load(args.params) if args.params else ParameterSet.paper()
    s = run_study(betas, args.out, params, threshold=args.threshold, lattice=not args.no_lattice,
                  plant=args.plant, progress=True, floor_ratio=args.floor_ratio)
    # the order rule's margin: J_N over its encoder-noise floor for each order (R_m <= floor ratio passes)
    rcols = sorted({int(k[1:]) for r in s["rows"] for k in r if k[:1] == "R" and k[1:].isdigit()})
    print(f"{'beta':>6} {'tau [ms]':>9} {'eq.10 [ms]':>10} {'order':>6} {'10% rule':>9}"
          + "".join(f" {'R' + str(m):>7}" for m in rcols)
          + ("   (R_m: J_N over its noise floor; the order is the smallest with R_m <= "
             f"{args.floor_ratio:g})" if rcols else ""))
    for r in s["rows"]:
        order, o10 = r.get("lattice_order"), r.get("lattice_order_10pct")
        print(f"{r['beta_counts']:6.0f} {r['tau_s']*1e3:9.3f} {r['tau_eq10_model_s']*1e3:10.3f} "
              f"{order if order is not None else '-':>6} {o10 if o10 is not None else '-':>9}"
              + "".join(f" {r[f'R{m}']:7.3g}" if r.get(f"R{m}") is not None else f" {'-':>7}" for m in rcols))
    print(f"study written to {args.out} ({', '.join(s['plots'])}, study.csv)")
    return 0
