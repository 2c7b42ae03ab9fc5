"""``pneumo export-modelica``: write the plant as a readable Modelica model.

    pneumo export-modelica [--params FILE] [--thermo MODE] [--spool-order N]
                           [--model-name NAME] --out PneumaticArm.mo

The model has the same equations as the CasADi plant (models/plant.py), every parameter with its
unit, description and source, and state start values from the trim at ``beta_mid_counts``.
``--thermo`` and ``--spool-order`` override the ``[options]`` of the parameter file.
Bad input raises ``ValueError``/``OSError`` (exit code 2 through :func:`pneumo_cli.cli.main`).
"""
from __future__ import annotations

from models.parameters import THERMO_MODES


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "export-modelica",
        help="write the plant as a Modelica model (.mo)",
        description="Write the plant as a readable Modelica model (same equations as the CasADi plant).",
    )
    p.add_argument("--params", metavar="FILE", default=None,
                   help="TOML parameter file ([parameters], [options]); default: the paper set")
    p.add_argument("--thermo", choices=THERMO_MODES, default=None,
                   help="chamber model (default: from --params, else full)")
    p.add_argument("--spool-order", type=int, choices=(0, 1, 2), default=None,
                   help="spool dynamics order (default: from --params, else 0)")
    p.add_argument("--model-name", default="PneumaticArm", metavar="NAME",
                   help="name of the Modelica model (default PneumaticArm)")
    p.add_argument("--out", required=True, metavar="FILE.mo", help="output file")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    p.set_defaults(func=run)


def run(args) -> int:
    import os

    from common.atomic import check_new_file
    from models.modelica import write_modelica
    from models.parameters import ParameterSet
    from models.plant import state_list

    check_new_file(args.out, args.force)
    if args.params and os.path.exists(args.out) and os.path.samefile(args.params, args.out):
        raise ValueError(f"--out '{args.out}' is the --params input file; write to another file")
    params = ParameterSet.load(args.params) if args.params else ParameterSet.paper()
    options = {}
    if args.thermo is not None:
        options["thermo"] = args.thermo
    if args.spool_order is not None:
        options["spool_order"] = args.spool_order
    if options:
        params = params.with_overrides(**options)
    path = write_modelica(params, args.out, model_name=args.model_name)
    nx = len(state_list(params.options))
    print(f"wrote {path} (model {args.model_name}, thermo {params.options.thermo}, "
          f"spool order {params.options.spool_order}, {nx} states, start at the trim at "
          f"beta = {params['beta_mid_counts']:g} counts)")
    return 0
