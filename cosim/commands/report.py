"""``pneumo report --out DIR``: the reproduction report (``DIR/report.md``, issue 11)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("report", help="run what the paper's claims need and write DIR/report.md",
                       description="One row per claim of the paper: statement, measured number, "
                                   "reproduced / partly / not, and why (cosim/report.py).")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=run)


def run(args) -> int:
    from cosim.report import write_report

    p = write_report(args.out)
    print(f"report: {p.resolve()}")
    return 0
