"""``pneumo fmu info PATH`` and ``pneumo fmu simulate PATH --out RESULTS.csv``.

``info`` prints what an FMU declares (interfaces, capabilities, states, default experiment, every
variable) and a suggested ``[plant]`` / ``[plant.mapping]`` ready to paste into a scenario.

``simulate`` runs the FMU open loop through :class:`fmu.loader.FmuPlant` (``bind``/``step``: the
same stepping and, for Model Exchange, the same integrator as the co-simulation master) and writes
a CSV with a ``time`` column and one column per output (array outputs as ``y[1]``, ``y[2]``...).
The first row is the state after initialisation at the start time; row k holds the outputs at
``t_k = t0 + k h`` after the step from ``t_{k-1}`` with the inputs of ``t_{k-1}`` (zero-order hold
over each step, as the master does).
"""
from __future__ import annotations

import io
import math
import sys
from pathlib import Path

import numpy as np

REAL_TYPES = ("Real", "Float64", "Float32")


def register(sub) -> None:
    p = sub.add_parser("fmu", help="inspect or simulate any FMU (info, simulate)",
                       description="Inspect an FMU's model description or run it open loop.")
    ss = p.add_subparsers(dest="fmu_command", metavar="ACTION")
    q = ss.add_parser("info", help="interfaces, capabilities, variables and a suggested [plant.mapping]",
                      description="Print what an FMU declares: FMI version, interfaces and model identifiers, "
                                  "capabilities, default experiment, every variable (causality, type, unit, "
                                  "start, range), and a [plant] table with a [plant.mapping] ready to paste "
                                  "into a scenario.")
    q.add_argument("path", metavar="PATH", help="the .fmu file")
    q.add_argument("--json", action="store_true", help="print one JSON document")
    q.set_defaults(func=run_info)
    s = ss.add_parser("simulate", help="open-loop run through the plant loader, results to CSV",
                      description="Run an FMU open loop through the same stepping (and, for Model Exchange, the "
                                  "same integrator) as the co-simulation master, and write a CSV with a time "
                                  "column [s] and one column per output. Inputs are held over each step.")
    s.add_argument("path", metavar="PATH", help="the .fmu file")
    s.add_argument("--kind", choices=["me", "cs"], help="interface to use (default: CS if offered, else ME)")
    s.add_argument("--fmi", type=int, choices=[2, 3], help="FMI version the FMU must have")
    s.add_argument("--stop-time", type=float, metavar="S", help="stop time [s] (default: DefaultExperiment, else 1 s)")
    s.add_argument("--step", type=float, metavar="S", help="communication step [s] (default: DefaultExperiment, else 1e-3 s)")
    s.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="parameter, constant input or start value of a state/output with initial=\"exact\"/\"approx\" "
                        "(repeatable; arrays: A=0,1,-4,-0.8)")
    s.add_argument("--input", metavar="TABLE.csv",
                   help="CSV with a 'time' column and one column per FMU input (linear interpolation)")
    s.add_argument("--hold", action="store_true", help="with --input: zero-order hold instead of linear "
                   "(discrete inputs are always held)")
    s.add_argument("--short-table", choices=["warn", "error"], default="warn",
                   help="with --input: a table that ends before --stop-time holds its last row and warns "
                        "(default), or is refused")
    s.add_argument("--plot", metavar="FILE.png", help="also plot the recorded outputs against time")
    s.add_argument("--outputs", metavar="NAME,...", help="outputs to record (default: every real output)")
    s.add_argument("--out", required=True, metavar="RESULTS.csv", help="the CSV to write")
    s.add_argument("--force", action="store_true", help="overwrite --out and --plot if they exist")
    s.add_argument("--isolate", choices=["always", "never", "auto"], default="auto",
                   help="run the FMU in a child process (auto, the default: always), so that an FMU that crashes "
                        "or hangs gives a fault with the rows so far in --out")
    s.add_argument("--timeout", type=float, default=None, metavar="SECONDS",
                   help="wall-clock limit; past it the FMU is stopped (even inside its C code), rows so far kept")
    s.set_defaults(func=run_simulate)
    p.set_defaults(func=lambda a: (_ for _ in ()).throw(
        ValueError("give an action: 'pneumo fmu info PATH' or 'pneumo fmu simulate PATH --out FILE.csv'")))


# ---------------------------------------------------------------------------------------------
# info


def run_info(args) -> int:
    import json

    from fmu.describe import describe, format_text, mapping_toml, suggest_mapping

    desc = describe(args.path)
    if args.json:
        m = suggest_mapping(desc)
        doc = dict(desc)
        doc["suggested_mapping"] = {k: v for k, v in m.items() if k != "reasons"}
        doc["suggested_mapping_reasons"] = m["reasons"]
        doc["suggested_toml"] = mapping_toml(desc, m)
        print(json.dumps(doc, indent=2, default=_json_default))
        return 0
    print(format_text(desc), end="")
    return 0


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)


# ---------------------------------------------------------------------------------------------
# simulate


def _parse_set(items, variables: dict) -> dict:
    """``NAME=VALUE`` strings -> {name: float or list of floats}; names checked against the FMU."""
    import difflib

    from fmu.variables import SETTABLE_TEXT, settable_before_init, what_it_is

    out: dict[str, float | list[float]] = {}
    settable = {n for n, v in variables.items()
                if settable_before_init(v["causality"], v["variability"], v["initial"])}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--set {item!r}: expected NAME=VALUE (e.g. --set tau=0.02 or --set A=0,1,-4,-0.8)")
        name, text = (s.strip() for s in item.split("=", 1))
        if name not in variables or name not in settable:
            close = difflib.get_close_matches(name, sorted(settable), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            if name in variables:
                v = variables[name]
                what = (f"is {what_it_is(v['causality'], v['variability'], v['initial'])} and cannot be set; "
                        f"FMI lets you set {SETTABLE_TEXT}")
            else:
                what = f"is not a variable of the FMU (settable: {SETTABLE_TEXT})"
            raise ValueError(f"--set {name}: '{name}' {what}{hint}")
        v = variables[name]
        parts = [p.strip() for p in text.split(",")]
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"--set {name}={text}: not a number (give a float, or a comma list for arrays)") from None
        if not all(math.isfinite(x) for x in vals):
            raise ValueError(f"--set {name}={text}: values must be finite")
        size = v["size"]
        if v["shape"]:
            fixed = all(isinstance(s, int) for s in v["shape"])
            if fixed and len(vals) == 1 and size > 1:
                vals = vals * size  # one value for every element
            if fixed and len(vals) != size:
                raise ValueError(f"--set {name}: {len(vals)} values given, the array has {size} "
                                 f"(shape {'x'.join(map(str, v['shape']))})")
            out[name] = vals
        else:
            if len(vals) != 1:
                raise ValueError(f"--set {name}: '{name}' is a scalar; give one value")
            out[name] = vals[0]
        if v["causality"] == "structuralParameter" or v["type"] not in REAL_TYPES:
            if any(x != int(x) for x in vals):
                raise ValueError(f"--set {name}={text}: '{name}' is {v['type']}; give a whole number")
    return out


def _input_table(path, hold: bool):
    from cosim.timetable import TimeTable

    return TimeTable.from_csv(path, interpolation="hold" if hold else "linear")


def _open_kwargs(args) -> dict:
    import inspect

    from fmu.loader import FmuPlant

    kw = {"kind": args.kind}
    if args.fmi is not None and "fmi_version" in inspect.signature(FmuPlant.open).parameters:
        kw["fmi_version"] = args.fmi
    return kw


def run_simulate(args) -> int:
    from common.atomic import check_new_file

    # checked here, before a child process starts, so that the refusal is the parent's one line
    check_new_file(args.out, args.force, "--out")
    if args.plot:
        check_new_file(args.plot, args.force, "--plot")
    if getattr(args, "isolate", "never") != "never":
        from cosim.isolation import run_command_isolated

        if args.timeout is not None and not (0 < args.timeout < math.inf):
            raise ValueError(f"--timeout {args.timeout:g}: give a positive number of seconds")
        return run_command_isolated(args.argv, args.out, args.timeout, "fmu simulate")
    if getattr(args, "timeout", None) is not None:
        raise ValueError("--timeout needs the FMU in a child process (only a child process can be stopped while "
                         "an FMU blocks in its C code): drop --isolate never")
    return _simulate(args)


def _simulate(args) -> int:
    from cosim.isolation import rows_buffer
    from fmu.describe import describe
    from fmu.errors import FmuCallError
    from fmu.loader import FmuPlant
    from common.atomic import atomic_write_text

    desc = describe(args.path)
    out = Path(args.out)     # checked (a new file or --force) by run_simulate
    if args.fmi is not None and desc["fmi_major"] != args.fmi:
        raise ValueError(f"--fmi {args.fmi}: the FMU is FMI {desc['fmi_version']}")
    if args.kind is not None and args.kind not in desc["interfaces"]:
        offered = [k for k in desc["interfaces"] if k in ("cs", "me")]
        raise ValueError(f"--kind {args.kind}: the FMU has no "
                         f"{'Co-Simulation' if args.kind == 'cs' else 'Model Exchange'} interface "
                         f"(it offers: {', '.join(offered) or 'none'})")
    variables = {v["name"]: v for v in desc["variables"]}
    values = _parse_set(args.set, variables)

    de = desc.get("default_experiment") or {}
    t0 = float(de.get("start_time") or 0.0)
    stop = args.stop_time if args.stop_time is not None else de.get("stop_time")
    if stop is None:
        stop = t0 + 1.0
    h = args.step if args.step is not None else (de.get("step_size") or 1e-3)
    if not (math.isfinite(stop) and stop > t0):
        raise ValueError(f"--stop-time {stop:g}: must be after the start time {t0:g} s")
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"--step {h:g}: must be > 0")
    if h > stop - t0 * (1 + 1e-12):
        raise ValueError(f"--step {h:g} s is longer than the run ({t0:g} to {stop:g} s): give --step <= "
                         f"{stop - t0:g} s or a later --stop-time")
    n = int(round((stop - t0) / h))
    if n < 1 or abs(n * h - (stop - t0)) > 1e-9 * max(1.0, stop - t0):
        n = max(1, int(math.ceil((stop - t0) / h - 1e-9)))
    if n > 10_000_000:
        raise ValueError(f"{n} steps of {h:g} s: too many; use a larger --step")

    table = None
    in_names: list[str] = []
    if args.input:
        table = _input_table(args.input, args.hold)
        in_names = list(table.names)
        for name in in_names:
            v = variables.get(name)
            if v is None or v["causality"] != "input":
                import difflib

                pool = sorted(k for k, x in variables.items() if x["causality"] == "input")
                close = difflib.get_close_matches(name, pool, n=3)
                raise ValueError(f"--input {args.input}: column '{name}' is not an input of the FMU"
                                 + (f"; did you mean {', '.join(close)}?" if close else "")
                                 + f" (inputs: {', '.join(pool) or 'none'})")
            if name in values:
                raise ValueError(f"input '{name}' is given both by --set and by --input")

    if args.outputs:
        out_vars = []
        for name in [s.strip() for s in args.outputs.split(",") if s.strip()]:
            base = name.split("[", 1)[0]
            if base not in variables:
                import difflib

                close = difflib.get_close_matches(base, sorted(variables), n=3)
                raise ValueError(f"--outputs: '{name}' is not a variable of the FMU"
                                 + (f"; did you mean {', '.join(close)}?" if close else ""))
            if variables[base]["type"] not in REAL_TYPES:
                raise ValueError(f"--outputs: '{name}' is {variables[base]['type']}; only real variables are recorded")
            out_vars.append(name)
    else:
        out_vars = [v["name"] for v in desc["variables"] if v["causality"] == "output" and v["type"] in REAL_TYPES]
    if not out_vars:
        raise ValueError("the FMU has no real outputs; name variables to record with --outputs")

    disc = [j for j, nm in enumerate(in_names) if variables[nm]["variability"] == "discrete"]
    held = None
    if table is not None:
        from cosim.plant_mapping import check_table_end
        from cosim.timetable import TimeTable

        warned: list = []
        check_table_end(table, stop, f"--input {args.input}", args.short_table, warned, "give --short-table warn")
        for w in warned:
            print(f"pneumo fmu: warning: {w} (--short-table error refuses it)", file=sys.stderr)
        # a discrete input changes only at events: held between the table's rows
        held = TimeTable(table.t, table.values, table.names, "hold", table.origin) if disc else None
    plant = FmuPlant.open(args.path, instance_name="simulate", **_open_kwargs(args))
    try:
        start = dict(values)
        if table is not None:
            u0 = table(t0)
            if held is not None:
                u0[disc] = held(t0 + 1e-9 * h)[disc]
            start.update({nm: float(x) for nm, x in zip(in_names, u0)})
        try:
            plant.setup(start_time=t0, start_values=start)
        except TypeError as exc:  # a loader without array start values
            raise ValueError(f"--set: {exc}") from None
        # array outputs element by element, with the shapes the structural parameters now give
        out_vars = [e for name in out_vars for e in
                    ([name] if "[" in name else plant.vars.element_names(plant.vars.by_name[name]))]
        io_ = plant.bind(inputs=in_names, outputs=out_vars)
        Y = rows_buffer((n + 1, len(out_vars)), ["time"] + [_csv_name(c) for c in out_vars], t0, h)
        T = t0 + h * np.arange(n + 1)
        Y[0] = io_.read()
        done, fault = n, None
        for k in range(n):
            # a hold table switches at its row times: look up just after the step start so that a row
            # at t_k is not missed by the rounding of t0 + k h
            u = (table(T[k] + 1e-9 * h) if args.hold else table(T[k])) if table is not None else None
            if held is not None and u is not None:  # held: made from the table
                u[disc] = held(T[k] + 1e-9 * h)[disc]
            try:
                Y[k + 1] = io_.step(h, u)
            except FmuCallError as exc:  # an FMU error status: keep the rows so far
                done, fault = k, exc
                break
    finally:
        plant.close()
    buf = io.StringIO()
    buf.write(",".join(["time"] + [_csv_name(c) for c in out_vars]) + "\n")
    for k in range(done + 1):
        buf.write(repr(float(T[k])) + "," + ",".join(repr(float(y)) for y in Y[k]) + "\n")
    atomic_write_text(out, buf.getvalue())
    if args.plot:
        _plot(T[:done + 1], Y[:done + 1], out_vars, args.plot, f"{Path(args.path).name}: open loop")
    if fault is not None:
        # a fault of the FMU, not of the command line: exit 1, as a run that ends in a fault
        print(f"pneumo fmu: fault: {fault}; the {done + 1} rows up to t = {T[done]:g} s are in {out}", file=sys.stderr)
        return 1
    print(f"{n} steps of {h:g} s from {t0:g} to {T[-1]:g} s, {len(out_vars)} outputs -> {out}")
    return 0


def _plot(T, Y, names, path, title) -> None:
    """The outputs against time, one panel per output (at most 12; the CSV has them all)."""
    from matplotlib.figure import Figure

    from common.atomic import save_figure

    k = min(len(names), 12)
    fig = Figure(figsize=(9, 1.6 + 1.6 * k))
    axes = fig.subplots(k, 1, sharex=True, squeeze=False)[:, 0]
    for j, ax in enumerate(axes):
        ax.plot(T, Y[:, j], lw=1.0)
        ax.set_ylabel(names[j])
        ax.grid(True, alpha=0.4)
    axes[0].set_title(title + ("" if len(names) <= k else f" (first {k} of {len(names)} outputs)"))
    axes[-1].set_xlabel("time [s]")
    save_figure(fig, path)


def _csv_name(name: str) -> str:
    return f'"{name}"' if ("," in name or '"' in name) else name
