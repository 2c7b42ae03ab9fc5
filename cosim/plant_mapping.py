"""The plant's variables the master uses (``[plant.mapping]``, ``plant.inputs``), checked against
what the plant has: a typo is an error naming the key and the plant's variables, never a silently
missing signal."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .result import PlantInfo


def plant_info(plant, kind: str) -> PlantInfo:
    """What actually runs: FMI version, interface and model identifier (summary.json)."""
    if hasattr(plant, "model_identifier"):
        return {"kind": kind, "fmi_version": plant.md.fmiVersion, "interface": plant.kind,
                "model_identifier": plant.model_identifier, "model_name": plant.md.modelName, "path": str(plant.path)}
    return {"kind": kind, "interface": type(plant).__name__}


def available_outputs(plant) -> list[str]:
    if hasattr(plant, "info"):
        return list(plant.info["outputs"])
    return list(plant.output_names)


#: what each mapping key must be (FMI causalities)
_SIGNAL_CAUSALITIES = {"input": ("input",), "beta": ("output", "local"), "dp": ("output", "local"),
                       "p_a": ("output", "local"), "p_b": ("output", "local")}


def preview_structural(plant, start_values: dict | None) -> None:
    """Let the plant's variable model give the shapes the structural parameters among
    ``start_values`` will give at setup (mapping checks run before setup)."""
    vars_ = getattr(plant, "vars", None)
    if vars_ is None:
        return
    st = dict(getattr(plant, "_structural", {}) or {})
    for n, x in (start_values or {}).items():
        v = vars_.by_name.get(n)
        if v is not None and v.causality == "structuralParameter":
            try:
                st[n] = int(float(x))
            except (TypeError, ValueError):
                pass  # refused with its message at setup
    vars_.structural = {**vars_.structural, **st}


def check_start(plant, start_values: dict) -> None:
    """Every ``[plant.start]`` name must be a variable FMI lets one set before initialisation;
    the message says what a refused variable is and what can be set."""
    vars_ = getattr(plant, "vars", None)
    if vars_ is None:
        return
    for name in start_values:
        try:
            vars_.start_variable(name, "plant.start")
        except ValueError as exc:
            raise ValueError(str(exc)) from None


def check_signal(plant, key: str, name: str):
    """``plant.mapping.<key> = name`` checked against the FMU's variable model: the input must be a
    Float input, beta/dp/p_a/p_b Float outputs (or locals); one element of an FMI 3 array
    (``y[1]``) is a signal, a whole array of more than one element is refused naming its shape.
    Returns the :class:`fmu.variables.Ref`; raises ValueError with the key in the message."""
    from fmu.variables import what_it_is

    vars_ = plant.vars
    allowed = _SIGNAL_CAUSALITIES[key]
    what = "input" if key == "input" else "output"
    try:
        base = vars_.by_name.get(name) or vars_.by_name.get(name.split("[", 1)[0].strip())
        if base is not None and base.causality not in allowed:
            pool = sorted(n for n, v in vars_.by_name.items() if v.causality in allowed)
            must = ("an input" if key == "input" else "an output (or local) variable")
            raise ValueError(f"'{base.name}' is {what_it_is(base.causality, base.variability, base.initial)}; "
                             f"{key} must be {must} of Float type (the FMU's {what}s: "
                             f"{', '.join(pool[:20]) or 'none'}{' ...' if len(pool) > 20 else ''})")
        r = vars_.resolve(name, allowed, what)
    except ValueError as exc:
        raise ValueError(f"plant.mapping.{key} = '{name}': {exc}") from None
    if r.offset is None and r.size != 1:
        shape = vars_.shape(r.var)
        raise ValueError(f"plant.mapping.{key} = '{name}': '{name}' is an array of shape "
                         f"{'x'.join(map(str, shape))}; name one element, e.g. '{name}[{', '.join('1' for _ in shape)}]' "
                         "(1-based, row-major)")
    return r


def variable_error(plant, name: str) -> str | None:
    """Why ``name`` is no variable of the plant (None: it is one)."""
    if hasattr(plant, "vars"):
        # the variable's name only: array elements are resolved at bind time, when FMI 3
        # structural parameters (set with the start values) have given the shapes
        base = name.split("[", 1)[0].strip()
        return None if base in plant.vars.by_name else "the plant has no variable of that name"
    return None if name in available_outputs(plant) else "no such output"


def check_table_end(table, stop: float, what: str, short: str, warnings: list | None,
                    fix: str = 'set short = "warn"') -> None:
    """A time table that ends before ``stop``: refused (``short = "error"``) or a warning (its last
    row is held)."""
    end = float(table.t[-1])
    if end >= stop - 1e-12 * max(1.0, abs(stop)):
        return
    msg = (f"{what}: the table ends at t = {end:g} s, before the end of the run at {stop:g} s; its last row "
           "is held from then on")
    if short == "error":
        raise ValueError(f"{msg}: refused; extend the table, or {fix}")
    if warnings is not None:
        warnings.append(msg)


def further_inputs(plant, spec, start_values: dict, stop: float | None = None, warnings: list | None = None) -> list:
    """Check ``plant.inputs`` (``spec``: the ``[plant]`` table); held values join
    ``start_values``, time tables are returned as ``[(input name, TimeTable)]`` to be set at every
    fine step. A discrete input's table is held between its rows (FMI: a discrete input changes
    only at events); a table ending before ``stop`` is refused or warned (``short``)."""
    if not spec.inputs:
        return []
    from .scenario import InputTable
    from .timetable import TimeTable

    info = plant.info["inputs"] if hasattr(plant, "info") else {}
    tables = []
    for name, val in spec.inputs.items():
        if name == spec.mapping.input:
            raise ValueError(f"plant.inputs.{name}: '{name}' is the input the controller drives "
                             "(plant.mapping.input); remove it from plant.inputs")
        if name not in info:
            raise ValueError(f"plant.inputs.{name}: the FMU has no input '{name}' "
                             f"(its inputs: {', '.join(info) or 'none'})")
        if isinstance(val, InputTable):
            col = val.column or name
            v = plant.vars.by_name.get(name) if hasattr(plant, "vars") else None
            interp = val.interpolation
            if v is not None and v.variability == "discrete":
                if "interpolation" in val.model_fields_set and interp == "linear":
                    raise ValueError(f"plant.inputs.{name}: '{name}' is a discrete input, which changes only at "
                                     "events; it cannot be interpolated linearly (use interpolation = \"hold\")")
                interp = "hold"
            tab = TimeTable.from_csv(val.table, interp, columns=[col])
            if stop is not None:
                check_table_end(tab, stop, f"plant.inputs.{name}", val.short, warnings)
            tables.append((name, tab))
        else:
            start_values[name] = val
    return tables


def check_mapping(plant, m, valve_input: bool, start_values: dict | None = None) -> None:
    """Every name in ``plant.mapping`` (``m``) must exist in the plant (a missing p_a/p_b would
    switch the pressure limits off). Only p_a/p_b left at their defaults may be absent (a plant
    without chamber pressures)."""
    check_start(plant, start_values or {})
    preview_structural(plant, start_values)
    outs = available_outputs(plant)
    hint = f"(the plant's outputs: {', '.join(outs[:20]) or 'none'}{' ...' if len(outs) > 20 else ''})"
    if valve_input and not m.dp:
        raise ValueError("plant.mapping.dp: the analog pressure loop needs the pressure-difference output "
                         "(or set plant.mapping.input_kind = \"command\")")
    if not m.input:
        raise ValueError("plant.mapping.input = '': a closed loop needs an input for the controller to drive "
                         "(a plant without inputs can be linearised or simulated open loop: "
                         "'pneumo linearize --plant', 'pneumo fmu simulate')")
    if hasattr(plant, "vars"):
        check_signal(plant, "input", m.input)
    for key in ("beta", "dp", "p_a", "p_b"):
        name = getattr(m, key)
        if not name or (key == "dp" and not valve_input):
            continue
        if key in ("p_a", "p_b") and key not in m.model_fields_set:
            continue
        if hasattr(plant, "vars") and name.split("[", 1)[0].strip() in plant.vars.by_name:
            check_signal(plant, key, name)
            continue
        why = variable_error(plant, name)
        if why is not None:
            raise ValueError(f"plant.mapping.{key} = '{name}': {why} {hint}; "
                             "fix the spelling" + (f", or leave plant.mapping.{key} out if the plant has no "
                                                   "such output" if key in ("p_a", "p_b") else ""))


def mapped_outputs(plant, m, valve_input: bool) -> tuple[list[str], int | None, int | None]:
    """The outputs the master reads, in order (beta, then dp for a valve-input plant, then the
    chamber pressures the plant has), and the positions of p_a and p_b among them (or None)."""
    outs = [m.beta]
    if valve_input:
        outs.append(m.dp)
    for key in ("p_a", "p_b"):
        name = getattr(m, key)
        if name and (name in available_outputs(plant) or key in m.model_fields_set):
            outs.append(name)  # explicit names were checked by check_mapping
    i_pa = outs.index(m.p_a) if m.p_a in outs else None
    i_pb = outs.index(m.p_b) if m.p_b in outs else None
    return outs, i_pa, i_pb


def constant_output_warnings(recorder, m, valve_input: bool, i_pa, i_pb) -> list[str]:
    """Warnings for mapped outputs that never changed over a run (every recorded controller
    instant equal): a plausible sign of a wrong mapping (an output not connected to the input, a
    variable the FMU never updates), which would otherwise pass silently."""
    n = getattr(recorder, "n", 0)
    if n < 3:
        return []
    cols = [("beta", m.beta, "beta_rad")]
    if valve_input:
        cols.append(("dp", m.dp, "dp_Pa"))
    if i_pa is not None:
        cols.append(("p_a", m.p_a, "p_a_Pa"))
    if i_pb is not None:
        cols.append(("p_b", m.p_b, "p_b_Pa"))
    out = []
    for key, name, col in cols:
        if col not in recorder:
            continue
        x = recorder.column(col)
        if len(x) and np.all(x == x[0]):
            out.append(f"plant output '{name}' (plant.mapping.{key}) stayed at {x[0]:.6g} over the whole run "
                       f"({n} recorded instants): check that it is the variable meant (an output the input "
                       "does not reach, or one the FMU never updates, reads as a constant)")
    return out
