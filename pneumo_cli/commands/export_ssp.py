"""``pneumo export-ssp SCENARIO --out system.ssp``: the closed loop of a scenario as an SSP 1.0 system
(the plant FMU, the controller FMU, their connections and start values; :mod:`cosim.ssp`)."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser(
        "export-ssp", help="write the closed loop of a scenario as an SSP (plant FMU + controller FMU)",
        description="Write SCENARIO's closed loop as an SSP 1.0 archive: SystemStructure.ssd with the components "
                    "plant (resources/plant.fmu) and ctrl (resources/ctrl.fmu, as 'pneumo build-fmu --controller'), "
                    "the connections plant.beta -> ctrl.beta, plant.dp -> ctrl.dp, ctrl.u_valve -> plant.u_valve and "
                    "the start values of both in a parameter set. 'pneumo run system.ssp --out DIR' runs it; "
                    "resources/plant.fmu may be replaced by another plant FMU with the same variables.")
    p.add_argument("scenario", help="built-in name (see 'pneumo scenarios') or a scenario TOML file")
    p.add_argument("--out", metavar="PATH.ssp", required=True, help="output file")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=None,
                   help="FMI version of the controller FMU (default: the plant FMU's)")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    p.set_defaults(func=run)


def run(args) -> int:
    from common.atomic import check_new_file
    from cosim.scenario import load_scenario
    from cosim.ssp import export_ssp

    check_new_file(args.out, args.force)
    print(export_ssp(load_scenario(args.scenario), args.out, args.fmi))
    return 0
