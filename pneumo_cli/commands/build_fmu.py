"""``pneumo build-fmu``: build an FMU of the plant, or of a scenario's controller.

    pneumo build-fmu --fmi {2,3} --kind {cs,me} [--params FILE.toml] --out PATH.fmu
    pneumo build-fmu --controller SCENARIO --fmi {2,3} --out PATH.fmu

FMI 2.0 and 3.0 Co-Simulation FMUs carry their own stiff solver; the FMI 3.0 Model Exchange FMU
is built from the same C sources (CasADi generates the model functions, ``fmu/c`` holds the FMI
framework). ``--controller``: a Co-Simulation FMU of the scenario's digital controller with its
quantisers, reference, events and the analog pressure loop (:mod:`cosim.controller_fmu`; the README's
"Use the controller in another tool"). Builds are cached (``$PNEUMO_CACHE``, default
``~/.cache/pneumo-cosim``); the default FMUs are compiled at install (pneumo_cli/prebuild.py), so only
other parameters need a C compiler. Bad input raises ``ValueError`` (exit code 2 through
:func:`pneumo_cli.cli.main`).
"""
from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "build-fmu",
        help="build an FMI 2.0/3.0 FMU of the plant (Co-Simulation or Model Exchange) or of a scenario's controller",
        description="Build an FMU of the built-in plant: FMI 2.0 or 3.0 Co-Simulation with its own stiff "
                    "solver, or FMI 3.0 Model Exchange. Builds are cached "
                    "(~/.cache/pneumo-cosim, or $PNEUMO_CACHE); the default ones are compiled at install, "
                    "others need a C compiler (gcc or $CC) once. With --controller SCENARIO: a Co-Simulation FMU "
                    "of the scenario's controller (inputs beta [rad], dp [Pa]; output u_valve [V]) that, coupled "
                    "with the plant FMU at every step 1/(control rate x fine ratio), gives the counts of 'pneumo run'.",
    )
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version")
    p.add_argument("--kind", choices=("cs", "me"), default="cs",
                   help="cs = Co-Simulation, me = Model Exchange (FMI 3 only)")
    p.add_argument("--params", metavar="FILE", default=None,
                   help="TOML parameter file ([parameters], [options]) for the start values")
    p.add_argument("--controller", metavar="SCENARIO", default=None,
                   help="build the controller FMU of this scenario (a built-in name or a TOML file) instead of "
                        "the plant's")
    p.add_argument("--out", metavar="PATH.fmu", required=True, help="output file")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    p.set_defaults(func=run)


def run(args) -> int:
    from common.atomic import check_new_file
    from fmu.build import build_fmu
    from models.parameters import ParameterSet

    check_new_file(args.out, args.force)
    if args.controller is not None:
        return _controller(args)
    if args.fmi == 2 and args.kind == "me":
        raise ValueError("FMI 2.0 Model Exchange is not available; use --fmi 3 --kind me, or --kind cs")
    params = ParameterSet.load(args.params) if args.params else None
    path = build_fmu(args.fmi, args.kind, params, out=args.out)
    print(path)
    return 0


def _controller(args) -> int:
    from cosim.controller_fmu import build_controller
    from cosim.scenario import load_scenario

    if args.kind != "cs":
        raise ValueError("--controller builds a Co-Simulation FMU: leave out --kind (or give --kind cs)")
    if args.params:
        raise ValueError("--params sets the plant's parameters; the controller FMU takes its settings from "
                         "the scenario (--controller SCENARIO)")
    print(build_controller(load_scenario(args.controller), args.fmi, out=args.out))
    return 0
