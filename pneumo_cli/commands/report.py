"""``pneumo report --out DIR``: the reproduction report (``DIR/report.md``)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("report", help="run what the paper's claims need and write DIR/report.md",
                       description="Run the scenarios and studies the paper's claims need and write the "
                                   "reproduction report DIR/report.md: one row per claim (statement, measured "
                                   "number, reproduced / partly / not, why, figure). Takes minutes; each step is "
                                   "announced on stderr.")
    p.add_argument("--out", required=True, help="output folder (report.md, the runs and figures)")
    add_quick(p)
    p.set_defaults(func=run)


def add_quick(p) -> None:
    """``--quick`` (also ``PNEUMO_QUICK=1``), shared with ``study paper``."""
    p.add_argument("--quick", action="store_true",
                   help="smoke test: smaller ensemble, MRAC sweep and ripple study; the report says so "
                        "(also PNEUMO_QUICK=1)")


def run(args) -> int:
    import os

    from studies.report import write_report

    quick = getattr(args, "quick", False) or os.environ.get("PNEUMO_QUICK", "") not in ("", "0")
    p = write_report(args.out, steps=True, quick=quick)
    print(f"report: {p.resolve()}")
    return 0
