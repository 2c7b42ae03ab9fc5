"""``pneumo params [--out FILE.toml]``: the parameter table (unit, value, source), or a TOML file to edit."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("params", help="list the plant parameters, or write them as a TOML file to edit",
                       description="Print every plant parameter with its value, unit, description and source, "
                                   "or write them all to a TOML file (--out) to edit and pass to --params or to "
                                   "a scenario's [plant.parameters].")
    p.add_argument("--params", metavar="FILE", help="start from this TOML file instead of the defaults")
    p.add_argument("--out", metavar="FILE.toml", help="write all values (and options) to this file")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    p.set_defaults(func=run)


def run(args) -> int:
    from common.atomic import check_new_file
    from models.parameters import PAPER_PARAMETERS, ParameterSet

    if args.out is not None:
        check_new_file(args.out, args.force)
        if args.params and _same_file(args.params, args.out):
            raise ValueError(f"--out '{args.out}' is the --params input file; write to another file")
    ps = ParameterSet.load(args.params) if args.params else ParameterSet.paper()
    if args.out:
        ps.save(args.out)
        print(f"wrote {args.out}: edit it and pass it with --params (or [plant.parameters] in a scenario)")
        return 0
    for p in PAPER_PARAMETERS:
        print(f"{p.name:18s} {ps[p.name]:>12.6g} {p.unit:10s} {p.description} [{p.source}]")
    print(f"options: {ps.options}")
    return 0


def _same_file(a, b) -> bool:
    import os

    try:
        return os.path.samefile(a, b)
    except OSError:
        return False
