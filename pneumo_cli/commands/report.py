"""``pneumo report --out DIR``: the reproduction report (``DIR/report.md``)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("report", help="run what the paper's claims need and write DIR/report.md",
                       description="Run the scenarios and studies the paper's claims need and write the "
                                   "reproduction report DIR/report.md: one row per claim (statement, measured "
                                   "number, reproduced / partly / not, why, figure). Takes minutes; each step is "
                                   "announced on stderr.")
    p.add_argument("--out", required=True, help="output folder (report.md, the runs and figures)")
    p.set_defaults(func=run)


def run(args) -> int:
    from studies.report import write_report

    p = write_report(args.out, steps=True)
    print(f"report: {p.resolve()}")
    return 0
