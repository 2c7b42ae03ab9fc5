"""``pneumo demo``: the README's main job.

Runs the paper's scenarios on the built-in plant FMU when the co-simulation master is available,
and the linearisation study along the stroke in any case; writes results and plots under ``--out``.
"""
from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("demo", help="the main job: paper scenarios and the linearisation study",
                       description="Run the paper's scenarios and the linearisation study; write plots.")
    p.add_argument("--out", default="results", help="output folder (default: results)")
    p.add_argument("--quick", action="store_true", help="shorter runs (for smoke tests)")
    p.set_defaults(func=run)


def run(args) -> int:
    import json

    import numpy as np

    from models.atomic import atomic_write_text
    from models.parameters import ParameterSet
    from models.study import plot_sweep, report_dict, sweep

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = ParameterSet.paper()
    step = 200 if args.quick else 50
    results = sweep(np.arange(100, 1101, step), params)
    plot_sweep(results, out / "linearization.png", params)
    reports = [report_dict(lin, dis, params) for lin, dis in results]
    atomic_write_text(out / "linearization.json", json.dumps(reports, indent=2))
    print(f"linearisation study: {len(results)} operating points -> {out / 'linearization.png'}")
    try:
        from cosim.commands.run import run_builtin_scenarios
    except ImportError:
        return 0
    return run_builtin_scenarios(out, quick=args.quick)
