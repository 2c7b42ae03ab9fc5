"""The plant's variables the master uses (``[plant.mapping]``, ``plant.inputs``), checked against
what the plant has: a typo is an error naming the key and the plant's variables, never a silently
missing signal."""
from __future__ import annotations


def plant_info(plant, kind: str) -> dict:
    """What actually runs: FMI version, interface and model identifier (summary.json)."""
    if hasattr(plant, "model_identifier"):
        return {"kind": kind, "fmi_version": plant.md.fmiVersion, "interface": plant.kind,
                "model_identifier": plant.model_identifier, "model_name": plant.md.modelName, "path": str(plant.path)}
    return {"kind": kind, "interface": type(plant).__name__}


def available_outputs(plant) -> list[str]:
    if hasattr(plant, "info"):
        return list(plant.info["outputs"])
    return list(plant.output_names)


def variable_error(plant, name: str) -> str | None:
    """Why ``name`` is no variable of the plant (None: it is one)."""
    if hasattr(plant, "vars"):
        # the variable's name only: array elements are resolved at bind time, when FMI 3
        # structural parameters (set with the start values) have given the shapes
        base = name.split("[", 1)[0].strip()
        return None if base in plant.vars.by_name else "the plant has no variable of that name"
    return None if name in available_outputs(plant) else "no such output"


def further_inputs(plant, spec, start_values: dict) -> list:
    """Check ``plant.inputs`` (``spec``: the ``[plant]`` table); held values join
    ``start_values``, time tables are returned as ``[(input name, TimeTable)]`` to be set at every
    fine step."""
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
            tables.append((name, TimeTable.from_csv(val.table, val.interpolation, columns=[col])))
        else:
            start_values[name] = val
    return tables


def check_mapping(plant, m, valve_input: bool) -> None:
    """Every name in ``plant.mapping`` (``m``) must exist in the plant (a missing p_a/p_b would
    switch the pressure limits off). Only p_a/p_b left at their defaults may be absent (a plant
    without chamber pressures)."""
    outs = available_outputs(plant)
    hint = f"(the plant's outputs: {', '.join(outs[:20]) or 'none'}{' ...' if len(outs) > 20 else ''})"
    if valve_input and not m.dp:
        raise ValueError("plant.mapping.dp: the analog pressure loop needs the pressure-difference output "
                         "(or set plant.mapping.input_kind = \"command\")")
    if hasattr(plant, "vars"):
        ins = list(plant.info["inputs"])
        if m.input not in ins:
            raise ValueError(f"plant.mapping.input = '{m.input}': the FMU has no input of that name "
                             f"(its inputs: {', '.join(ins) or 'none'})")
    for key in ("beta", "dp", "p_a", "p_b"):
        name = getattr(m, key)
        if not name or (key == "dp" and not valve_input):
            continue
        if key in ("p_a", "p_b") and key not in m.model_fields_set:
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
