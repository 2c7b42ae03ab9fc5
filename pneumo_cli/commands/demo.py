"""``pneumo demo``: the README's main job.

Runs every paper scenario and the scenarios beyond it on the built-in plant FMU
(``--out/<scenario>/``), the linearisation study along the stroke (``--out/study/``) and the
reproduction report (``--out/report/report.md``), writing results and plots.
"""
from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("demo", help="the main job: paper scenarios and the linearisation study",
                       description="Run every paper scenario and those beyond it, the linearisation study "
                                   "and the reproduction report; write results and plots to --out (minutes; "
                                   "one line per step).")
    p.add_argument("--out", default="results", help="output folder")
    p.add_argument("--quick", action="store_true", help="shorter runs, a coarser study and no report (smoke test)")
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np

    from pneumo_cli.commands.run import run_builtin_scenarios
    from studies.study import run_study
    from models.parameters import ParameterSet

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out '{out}' is a file; give a folder for the results")
    out.mkdir(parents=True, exist_ok=True)
    rc = run_builtin_scenarios(out, quick=args.quick)
    step = 250 if args.quick else 50
    study = run_study(np.arange(100, 1101, step), out / "study", ParameterSet.paper(),
                      progress=not args.quick)
    orders = ", ".join(f"{r['beta_counts']:.0f}:{r.get('lattice_order', '-')}" for r in study["rows"])
    print(f"linearisation study ({len(study['rows'])} angles; lattice order by beta {orders}) -> {out / 'study'}")
    if not args.quick:
        from studies.report import write_report

        rep = write_report(out / "report", runs_dir=out, steps=True)
        print(f"reproduction report (one row per claim of the paper) -> {rep}")
    print(f"main job done: see {out.resolve()}/<scenario>/tracking.png and {out.resolve()}/study/*.png")
    return rc
