"""The file-format reference (``docs/reference.md``), generated from the pydantic models of
:mod:`cosim.scenario` and :mod:`cosim.sweep_file`, the columns of ``results.csv``
(:func:`cosim.run_record.run_columns`) and the time-table reader, so that it cannot drift from
the code: ``tests/test_reference_doc.py`` checks that the committed file equals :func:`generate`.

    python -m studies.reference_doc            # rewrite docs/reference.md
    python -m studies.reference_doc --check    # exit 1 if it is out of date
"""
from __future__ import annotations

import argparse
import math
import re
import sys
import types
import typing
from pathlib import Path

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

DOC_PATH = Path(__file__).resolve().parents[1] / "docs" / "reference.md"

#: type words of the sweep file's fields, which are validated by hand (``Any`` in the models)
_ANY_TYPES = {"scenario": "string or table", "n": "integer", "seed": "integer", "low": "number",
              "high": "number", "log": "boolean", "choices": "list", "case_results": "boolean"}

_UNIT = re.compile(r"\s*\[([^\]]+)\]")


def _plain(text: str) -> str:
    """Docstring text without reStructuredText markup, on one line."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"`\1`", text)
    text = text.replace("``", "`")
    return " ".join(text.split())


def _intro(model) -> list[str]:
    """The model's docstring as plain paragraphs."""
    doc = (model.__doc__ or "").strip()
    return [p for para in doc.split("\n\n") if (p := _plain(para))] if doc else []


def _strip(ann):
    """The annotation without ``Annotated`` and ``None`` (returns ``(annotation, optional)``)."""
    optional = False
    while True:
        origin = typing.get_origin(ann)
        if origin is typing.Annotated:
            ann = typing.get_args(ann)[0]
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(ann) if a is not type(None)]
            optional = optional or len(args) < len(typing.get_args(ann))
            if len(args) == 1:
                ann = args[0]
            else:
                return typing.Union[tuple(args)], optional
        else:
            return ann, optional


def _type(ann, name: str = "") -> str:
    ann, _ = _strip(ann)
    origin = typing.get_origin(ann)
    if ann is typing.Any:
        return _ANY_TYPES[name]
    if origin is typing.Literal:
        return " \\| ".join(f'`{v!r}`'.replace("'", '"') for v in typing.get_args(ann))
    if origin is typing.Union:
        return " or ".join(_type(a) for a in typing.get_args(ann))
    if origin is list:
        return "list of tables" if _model_of(ann) else f"list of {_type(typing.get_args(ann)[0])}s"
    if origin is tuple:
        return "[" + ", ".join(_type(a) for a in typing.get_args(ann)) + "]"
    if origin is dict:
        return "table"
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return "table"
    return {float: "number", int: "integer", bool: "boolean", str: "string"}.get(ann, getattr(ann, "__name__", str(ann)))


def _default(field) -> str:
    if field.is_required():
        return "required"
    if field.default_factory is not None:
        v = field.default_factory()
        return "(table below)" if isinstance(v, BaseModel) else f"`{v!r}`".replace("'", '"')
    v = field.default
    if v is None or v is PydanticUndefined:
        return "none"
    if isinstance(v, bool):
        return f"`{str(v).lower()}`"
    if isinstance(v, float):
        return "`inf`" if math.isinf(v) else f"`{v:.6g}`"
    if isinstance(v, str):
        return f'`"{v}"`'
    return f"`{v}`"


def _model_of(ann):
    """The model of a sub-table (``[name]``), of an array of tables (``[[name]]``: returns the
    list of models) or ``None``."""
    ann, _ = _strip(ann)
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    if typing.get_origin(ann) is list:
        inner, _ = _strip(typing.get_args(ann)[0])
        if typing.get_origin(inner) is typing.Union:
            return [a for a in typing.get_args(inner) if isinstance(a, type) and issubclass(a, BaseModel)]
        if isinstance(inner, type) and issubclass(inner, BaseModel):
            return [inner]
    return None


def _rows(model, where: str) -> list[str]:
    rows = ["| key | type | default | unit | description |", "|---|---|---|---|---|"]
    for name, field in model.model_fields.items():
        desc = field.description
        if not desc:
            raise ValueError(f"{where}.{name}: no description; give the field a description (with its [unit])")
        m = _UNIT.search(desc)
        unit = m.group(1) if m else ""
        if m:
            desc = desc[:m.start()] + desc[m.end():]
        desc = _plain(desc).replace("|", "\\|")
        rows.append(f"| `{name}` | {_type(field.annotation, name)} | {_default(field)} | {unit} | {desc} |")
    return rows


def _tables(model, path: str, out: list[str], title: str | None = None, level: int = 3) -> None:
    """The table of ``model`` at ``path`` and, after it, those of its sub-tables."""
    title = title or (f"[{path}]" if path else None)
    out += [f"{'#' * level} `{title}`" if title else f"{'#' * level} Top level", ""]
    if path:  # the top levels are introduced by their section
        for para in _intro(model):
            out += [para, ""]
    out += _rows(model, path or "(top level)") + [""]
    for name, field in model.model_fields.items():
        sub = _model_of(field.annotation)
        key = f"{path}.{name}" if path else name
        if isinstance(sub, list):
            for m in sub:
                kind = m.model_fields.get("kind")
                tag = typing.get_args(_strip(kind.annotation)[0])[0] if kind is not None else None
                _tables(m, key, out, title=f'[[{key}]] kind = "{tag}"' if tag else f"[[{key}]]", level=level)
        elif sub is not None:
            _tables(sub, key, out, level=level)


def _scenario_section() -> list[str]:
    from cosim.scenario import InputTable, Scenario

    out = ["## Scenario files", "",
           "A scenario is a TOML file (`pneumo run FILE`, `cosim.load_scenario(FILE)`); the built-in ones in "
           "`cosim/scenarios/` are examples to copy. Every key is optional except where it says *required*. "
           "Unknown keys are refused, and so are wrong types: a string is not a number (`nominal = \"600\"` is "
           "refused, `nominal = 600` is a number), a number is not a boolean, and `2.0` is not an integer.", ""]
    _tables(Scenario, "", out)
    out += ["### `[plant.inputs]`", "",
            "Further inputs of a third-party FMU (besides `plant.mapping.input`): `NAME = 0.5` (a number held "
            "for the whole run), a list of numbers for an FMI 3 array input, or an inline table "
            "`NAME = { table = \"file.csv\", column = \"p\", interpolation = \"linear\" }` with the keys:", ""]
    out += _rows(InputTable, "plant.inputs.NAME") + [""]
    out += ["The table is a CSV file in the format of [Time tables](#time-tables-plantinputs-fmu-simulate---input).",
            ""]
    return out


def _sweep_section() -> list[str]:
    from cosim.sweep_file import MAX_CASES, Distribution, SweepFile

    out = ["## Sweep files", "",
           "A sweep file (`pneumo sweep FILE --out DIR`, `cosim.sweep(FILE)`) names a scenario and the cases to "
           "run: the grid's Cartesian product, each combined with every random sample (no grid and no random: "
           f"one case). Keys of `[base]`, `[grid]` and `[random.params]` are dotted paths into the scenario "
           "(`reference.nominal`, `controller.forgetting`, `plant.parameters.kp`; quote them in TOML). At most "
           f"{MAX_CASES} cases; every case is validated as a scenario before anything runs.", "",
           "```toml", 'scenario = "paper-fig7"', "[base]", "duration = 8.0", "[grid]",
           '"reference.nominal" = [300, 600, 900]', '"controller.forgetting" = [0.95, 0.98]', "[random]", "n = 20",
           "seed = 1", "[random.params]", '"plant.parameters.kp" = { low = 1.0e-5, high = 2.0e-5 }',
           '"controller.order" = { choices = [2, 3] }', "```", ""]
    _tables(SweepFile, "", out)
    out += ["### `[random.params]` entries", "", "`\"dotted.key\" = { ... }` with:", ""]
    out += _rows(Distribution, "random.params.KEY") + [""]
    return out


def _csv_section() -> list[str]:
    from cosim.run_record import run_columns
    from cosim.scenario import ControllerSpec
    from cosim.timetable import INTERPOLATIONS

    cols, _ = run_columns(ControllerSpec())
    out = ["## CSV files", "",
           "### Data for `pneumo identify`", "",
           "A CSV file with a header row and one row per controller sample (sampled at `--rate`, 91 Hz by "
           "default). `--input COL` names the input column [V], `--output COL` the output column [counts], "
           "`--reference COL` (iv estimators) the desired-position column [counts]; other columns are ignored. "
           "Blank rows are skipped; every value of the named columns must be a finite number (the error names "
           "the row). The ARMA model (eq. 13) has no constant term: data around an operating point (angles near "
           "600 counts) need `--detrend mean`. A `results.csv` of `pneumo run` is such a file:", "",
           "```sh", "pneumo identify results.csv --input u_ctrl_V --output beta_counts --order 2 --detrend mean",
           "```", "",
           "### `results.csv` (written by `pneumo run`, read by `identify`)", "",
           "One row per recorded controller instant (every `outputs.decimation`-th); the unit is the name's "
           "suffix (`df.attrs[\"units\"]` in Python). The columns of an order-2 adaptive run (order n: "
           "`theta_a1..an`, `theta_b1..bn`; a lead-only run has no `theta_*`):", "",
           "| column | unit | what it is |", "|---|---|---|"]
    out += [f"| `{n}` | {u} | {d} |" for n, u, d in cols] + [""]
    out += ["### Time tables (`[plant.inputs]`, `fmu simulate --input`)", "",
            "A CSV file with a header row holding a `time` column [s] and one column per signal (in the "
            "signal's own unit). Rows whose first cell starts with `#` are comments. `time` must not decrease. "
            f"Interpolation between rows: {', '.join(f'`{i}`' for i in INTERPOLATIONS)} (linear, or the value "
            "of the last row at or before t); before the first row and after the last the end values are held. "
            "A `[plant.inputs]` entry reads `column` (default: the input's name):", "",
            "```csv", "time,p", "0.0,6.0e5", "10.0,6.0e5", "10.5,4.5e5", "```", ""]
    return out


def generate() -> str:
    """The text of ``docs/reference.md``."""
    out = ["# File formats", "",
           "<!-- generated by `python -m studies.reference_doc` from the pydantic models in cosim/scenario.py and "
           "cosim/sweep_file.py; do not edit by hand -->", "",
           "Scenario files, sweep files and the CSV files the command line reads and writes. Units are SI "
           "inside the models; angles are in encoder counts (4000 per revolution) and voltages in V at the "
           "sensor/actuator boundary.", ""]
    out += _scenario_section() + _sweep_section() + _csv_section()
    return "\n".join(out).rstrip() + "\n"


def main(argv=None) -> int:
    from common.helpformat import HelpFormatter

    ap = argparse.ArgumentParser(prog="python -m studies.reference_doc", formatter_class=HelpFormatter,
                                 description="Write docs/reference.md from the scenario and sweep models.")
    ap.add_argument("--check", action="store_true", help="only check that the file is up to date (exit 1 if not)")
    ap.add_argument("--out", default=str(DOC_PATH), help="the file to write")
    args = ap.parse_args(argv)
    text = generate()
    path = Path(args.out)
    if args.check:
        ok = path.exists() and path.read_text() == text
        print(f"{path}: {'up to date' if ok else 'out of date; run python -m studies.reference_doc'}")
        return 0 if ok else 1
    from common.atomic import atomic_write_text

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, text)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
