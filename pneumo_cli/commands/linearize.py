"""``pneumo linearize``: trim, linearisation and exact discretisation at an arm angle."""
from __future__ import annotations

import json

import numpy as np


def register(sub) -> None:
    p = sub.add_parser(
        "linearize",
        help="linearise the plant at an arm angle (trim, A/B/C/D, tau, ARMA of eq. 13 and 18)",
        description="Trim the plant at an arm angle, linearise it (A, B, C, D in SI units, states with "
                    "units) and discretise it at the controller rate (zero-order hold, pressure loop closed): "
                    "tau, the ARMA model of eq. 13 and section 5's reduced model (eq. 18). With --plant: "
                    "any Model Exchange FMU.",
    )
    p.add_argument("--beta", type=float, help="arm angle [counts] (600 = midstroke)")
    p.add_argument("--params", metavar="FILE",
                   help="TOML parameter file ([parameters], [options]; 'pneumo params --out' writes one); "
                        "default: the paper's set")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--sweep", metavar="FROM:TO:STEP", help="linearise at every angle of a range [counts], e.g. 100:1100:50")
    p.add_argument("--plot", metavar="FILE.png", help="with --sweep: plot tau and the poles against beta")
    p.add_argument("--force", action="store_true", help="overwrite --plot if it exists")
    g = p.add_argument_group("plant FMU (any Model Exchange FMU, see studies/fmu_study.py)")
    g.add_argument("--plant", metavar="FILE.toml",
                   help="TOML file with a [plant] table as in a scenario: linearise that FMU instead")
    g.add_argument("--trim", action="store_true",
                   help="with --plant: linearise at a steady state (beta held at its initial value)")
    g.add_argument("--rate", type=float, metavar="HZ", help="with --plant: controller rate [Hz] (default 91)")
    g.add_argument("--kp", type=float, help="with --plant: analog pressure-loop gain [V/Pa]")
    g.add_argument("--dp-gain", type=float, help="with --plant: pressure command per D/A volt [Pa/V]")
    g.add_argument("--method", choices=["auto", "dd", "fd"], default="auto",
                   help="with --plant: directional derivatives (dd), central differences (fd) or auto")
    p.set_defaults(func=run)


#: most angles of one --sweep (each is a trim and a linearisation)
MAX_POINTS = 2000


def angle_range(a: float, b: float, c: float, what: str, limit: int = MAX_POINTS) -> np.ndarray:
    """``a, a + c, ... <= b`` (counts), refused unless finite, ordered and at most ``limit`` points."""
    import math

    if not all(math.isfinite(x) for x in (a, b, c)):
        raise ValueError(f"{what}: FROM, TO and STEP must be finite numbers (counts)")
    if c <= 0 or b < a:
        raise ValueError(f"{what}: need FROM <= TO and STEP > 0 (counts)")
    n = math.floor((b - a) / c + 0.5) + 1
    if n > limit:
        raise ValueError(f"{what}: {n:.3g} angles; the limit is {limit}: use a larger STEP "
                         f"(>= {(b - a) / (limit - 1):.3g} counts) or a shorter range")
    return np.arange(a, b + 0.5 * c, c)


def _parse_range(text: str) -> np.ndarray:
    try:
        a, b, c = (float(x) for x in text.split(":"))
    except ValueError:
        raise ValueError(f"--sweep {text!r}: expected FROM:TO:STEP in counts, e.g. 100:1100:50") from None
    return angle_range(a, b, c, f"--sweep {text!r}")


def _run_plant(args) -> int:
    from studies.fmu_study import linearise_plant, load_plant_file, print_report

    for flag, val in (("--beta", args.beta), ("--sweep", args.sweep), ("--plot", args.plot), ("--params", args.params)):
        if val is not None:
            raise ValueError(f"{flag} does not apply with --plant (the plant file gives parameters and start values)")
    for flag, val in (("--rate", args.rate), ("--kp", args.kp), ("--dp-gain", args.dp_gain)):
        if val is not None and not (0 < val < float("inf")):
            raise ValueError(f"{flag} must be a finite number > 0")
    pf = load_plant_file(args.plant)
    rep = linearise_plant(pf, trim=args.trim, kp=args.kp, dp_gain=args.dp_gain,
                          Ts=1.0 / args.rate if args.rate else None, method=args.method)
    if args.json:
        print(json.dumps(rep, indent=2))
        return 0
    print_report(rep)
    return 0


def run(args) -> int:
    from models.parameters import ParameterSet

    if getattr(args, "plant", None):
        return _run_plant(args)
    for flag in ("trim", "rate", "kp", "dp_gain"):
        if getattr(args, flag, None):
            raise ValueError(f"--{flag.replace('_', '-')} needs --plant FILE.toml")
    from models.study import operating_point_report, plot_sweep, sweep

    params = ParameterSet.load(args.params) if args.params else ParameterSet.paper()
    if args.sweep:
        if args.plot:
            from common.atomic import check_new_file

            check_new_file(args.plot, args.force, "--plot")
        results = sweep(_parse_range(args.sweep), params)
        rows = [
            {"beta_counts": lin.trim.beta_counts, "tau_s": lin.tau, "tau_eq10_s": lin.tau_eq10,
             "J_hat": dis.reduced.J_hat,
             "max_pole_real": float(np.max(lin.poles_closed_pressure_loop.real))}
            for lin, dis in results
        ]
        if args.plot:
            plot_sweep(results, args.plot, params)
        if args.json:
            print(json.dumps(rows, indent=2))
        else:
            print(f"{'beta [counts]':>14} {'tau [ms]':>9} {'eq.10 [ms]':>11} {'J_hat [V s2/count]':>19}")
            for r in rows:
                print(f"{r['beta_counts']:14.0f} {r['tau_s']*1e3:9.3f} {r['tau_eq10_s']*1e3:11.3f} {r['J_hat']:19.4e}")
            if args.plot:
                print(f"plot written to {args.plot}")
        return 0
    if args.beta is None:
        raise ValueError("give --beta COUNTS (e.g. --beta 600) or --sweep FROM:TO:STEP")
    if not np.isfinite(args.beta):
        raise ValueError(f"--beta {args.beta}: give a finite angle in counts (e.g. --beta 600)")
    if args.plot:
        raise ValueError("--plot needs --sweep FROM:TO:STEP")
    rep = operating_point_report(args.beta, params)
    if args.json:
        print(json.dumps(rep, indent=2))
        return 0
    _print_table(rep)
    return 0


def _print_table(rep: dict) -> None:
    print(f"Operating point at beta = {rep['beta_counts']:g} counts")
    units = dict(zip(rep["state_names"], rep.get("state_units") or []))
    for k, v in rep["operating_point"].items():
        print(f"  {k:8s} = {v: .6g} {units.get(k, '')}".rstrip())
    print(f"  u_trim   = {rep['u_trim_V']: .4g} V   (valve voltage holding the arm)")
    print(f"  dp_trim  = {rep['dp_trim_Pa']: .6g} Pa")
    print(f"Pressure loop: kp = {rep['kp_V_per_Pa']:.3g} V/Pa, tau = {rep['tau_pressure_loop_s']*1e3:.3f} ms "
          f"(eq. 10: {rep['tau_eq10_s']*1e3:.3f} ms)")
    print("Continuous poles, pressure loop closed [1/s]:")
    for re_, im in rep["poles_continuous"]:
        print(f"  {re_: .5g} {im:+.5g}j")
    print(f"Discrete model at Ts = {rep['Ts']:.6g} s (D/A volts -> counts), order {len(rep['arma_full']['a'])}:")
    print("  a = " + " ".join(f"{v: .6g}" for v in rep["arma_full"]["a"]))
    print("  b = " + " ".join(f"{v: .6g}" for v in rep["arma_full"]["b"]))
    red = rep["reduced"]
    print(f"Reduced third-order model (section 5): J_hat = {red['J_hat']:.5g} V s^2/count, tau = {red['tau_s']*1e3:.3f} ms")
    print("  a = " + " ".join(f"{v: .6g}" for v in red["arma"]["a"]))
    print("  b = " + " ".join(f"{v: .6g}" for v in red["arma"]["b"]))
