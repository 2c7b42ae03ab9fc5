"""``pneumo study linearise --from 100 --to 1100 --step 50 --out DIR``."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("study", help="studies along the stroke (linearise)")
    ss = p.add_subparsers(dest="study", metavar="STUDY")
    q = ss.add_parser("linearise", aliases=["linearize"],
                      help="tau, poles/zeros, Bode and lattice-chosen order against beta")
    q.add_argument("--from", dest="start", type=float, default=100.0, help="first angle [counts]")
    q.add_argument("--to", dest="stop", type=float, default=1100.0, help="last angle [counts]")
    q.add_argument("--step", type=float, default=50.0, help="angle step [counts]")
    q.add_argument("--params", metavar="FILE", help="TOML parameter file")
    q.add_argument("--no-lattice", action="store_true", help="skip the co-simulated identification runs")
    q.add_argument("--threshold", type=float, default=0.1, help="order rule: relative J_N improvement (0.1)")
    q.add_argument("--plant", choices=["builtin", "casadi"], default="builtin", help="plant for identification")
    q.add_argument("--out", required=True)
    q.set_defaults(func=run)
    p.set_defaults(func=lambda a: (_ for _ in ()).throw(ValueError("give a study: 'pneumo study linearise ...'")))


def run(args) -> int:
    import numpy as np

    from cosim.study import run_study
    from models.parameters import ParameterSet

    if args.step <= 0 or args.stop < args.start:
        raise ValueError("need --from <= --to and --step > 0 (counts)")
    if not (0 < args.threshold < 1):
        raise ValueError("--threshold must lie in (0, 1)")
    params = ParameterSet.load(args.params) if args.params else ParameterSet.paper()
    betas = np.arange(args.start, args.stop + 0.5 * args.step, args.step)
    s = run_study(betas, args.out, params, threshold=args.threshold, lattice=not args.no_lattice,
                  plant=args.plant, progress=True)
    print(f"{'beta':>6} {'tau [ms]':>9} {'eq.10 [ms]':>10} {'order':>6}")
    for r in s["rows"]:
        order = r.get("lattice_order")
        print(f"{r['beta_counts']:6.0f} {r['tau_s']*1e3:9.3f} {r['tau_eq10_model_s']*1e3:10.3f} "
              f"{order if order is not None else '-':>6}")
    print(f"study written to {args.out} ({', '.join(s['plots'])}, study.csv)")
    return 0
