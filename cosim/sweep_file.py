"""Sweep files: the schema (pydantic models, like :mod:`cosim.scenario`), the cases they expand
to, and each case's identity. Running the cases is :mod:`cosim.sweeps`'s job.

A sweep file (TOML)::

    scenario = "paper-fig7"          # built-in name or scenario file (relative to this file)
    [base]                           # optional overrides applied to every case (dotted keys)
    duration = 8.0
    [grid]                           # Cartesian product
    "reference.nominal" = [300, 600, 900]
    "controller.forgetting" = [0.95, 0.98]
    [random]                         # and/or a seeded random sample
    n = 20
    seed = 1
    [random.params]
    "plant.parameters.kp" = { low = 1.0e-5, high = 2.0e-5 }
    "controller.order" = { choices = [2, 3] }
    [outputs]
    case_results = false             # also keep each case's results.csv and summary.json

Keys are dotted paths into the scenario (``plant.parameters.<name>`` for plant parameters).
Errors name the key (``grid.controller.order: ...``) and the limits; every case is validated as
a scenario before anything runs. At most :data:`MAX_CASES` cases (grid product times ``random.n``).
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, field_validator, model_validator

from models.tomlfile import read_toml

#: most cases of one sweep (grid product times random.n)
MAX_CASES = 10_000


class SweepError(ValueError):
    """A sweep file is invalid; the message names the key."""


# ---------------------------------------------------------------------------------- the schema
def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and abs(x) <= 1e300


def _grid_values(v):
    if not isinstance(v, list) or not v:
        raise ValueError("must be a non-empty list of values")
    return v


class _Table(BaseModel):
    """A TOML table with known keys only; anything else than a table is refused with
    :attr:`not_a_table`."""

    model_config = ConfigDict(extra="forbid")
    not_a_table: ClassVar[str] = "must be a table"

    @model_validator(mode="before")
    @classmethod
    def _a_table(cls, v):
        if not isinstance(v, dict):
            raise ValueError(cls.not_a_table)
        return v


class Distribution(_Table):
    """One sampled parameter: ``{low, high}`` (uniform; ``log = true``: log-uniform) or
    ``{choices}``; ``choices`` wins when both are given."""

    not_a_table: ClassVar[str] = "must be a table {low, high} or {choices}"
    low: Any = Field(None, description="lowest value (uniform between low and high)")
    high: Any = Field(None, description="highest value")
    log: Any = Field(False, description="true: log-uniform (needs low > 0)")
    choices: Any = Field(None, description="a list to draw from with equal probability (wins over low/high)")

    @model_validator(mode="after")
    def _valid(self):
        if "choices" in self.model_fields_set:
            if not isinstance(self.choices, list) or not self.choices:
                raise ValueError("choices: must be a non-empty list")
            return self
        if not {"low", "high"} <= self.model_fields_set:
            raise ValueError("give low and high (uniform, optional log = true) or choices")
        lo, hi = self.low, self.high
        if not (_is_num(lo) and _is_num(hi) and lo <= hi):
            raise ValueError(f"need finite numbers low <= high (|value| <= 1e300), got low = {lo!r}, high = {hi!r}")
        if self.log and not lo > 0:
            raise ValueError(f"log = true needs low > 0, got low = {lo!r}")
        return self

    def draw(self, rng):
        if "choices" in self.model_fields_set:
            return self.choices[int(rng.integers(len(self.choices)))]
        if self.log:
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        return float(rng.uniform(self.low, self.high))


class RandomSample(_Table):
    """``[random]``: ``n`` cases drawn with ``seed`` from ``[random.params]``."""

    not_a_table: ClassVar[str] = "must be a table with n, seed and [random.params]"
    n: Any = Field(None, validate_default=True, description="number of samples (required; each is combined "
                                                            "with every grid case)")
    seed: Any = Field(0, description="seed of the random generator: the same seed draws the same cases")
    params: dict[str, Distribution] = Field(None, validate_default=True, description="dotted key = "
                                            "{ low, high, log } or { choices = list } (required)")

    @field_validator("n", mode="before")
    @classmethod
    def _n(cls, v):
        if not _is_int(v) or v < 1:
            raise ValueError("must be a positive integer")
        return v

    @field_validator("seed", mode="before")
    @classmethod
    def _seed(cls, v):
        if not _is_int(v) or not (0 <= v < 2**63):
            raise ValueError(f"must be an integer in [0, 2^63), got {v!r}")
        return v

    @field_validator("params", mode="before")
    @classmethod
    def _params(cls, v):
        v = v or {}
        if not isinstance(v, dict):
            raise ValueError("must be a table of dotted key = {low, high} or {choices}")
        if not v:
            raise ValueError("give at least one parameter to sample")
        return v


class SweepOutputs(_Table):
    not_a_table: ClassVar[str] = "must be a table (case_results = true/false)"
    case_results: Any = Field(False, description="also keep each case's results.csv and summary.json "
                                                 "(cases/<id>/)")

    @field_validator("case_results", mode="before")
    @classmethod
    def _bool(cls, v):
        if not isinstance(v, bool):
            raise ValueError(f"must be true or false (a TOML boolean, without quotes), got {v!r}")
        return v


def _table_or_empty(v):
    return v or {}  # an empty (or false) value means the table is not given


class SweepFile(_Table):
    """The document of a sweep file (see the module docstring)."""

    scenario: Any = Field(description="built-in scenario name, a scenario file (relative to the sweep file) "
                                      "or an inline table (required)")
    base: Annotated[dict[str, Any], BeforeValidator(_table_or_empty)] = Field(
        default_factory=dict, description="dotted key = value applied to every case")
    grid: Annotated[dict[str, Annotated[list[Any], BeforeValidator(_grid_values)]],
                    BeforeValidator(_table_or_empty)] = Field(
        default_factory=dict, description="dotted key = list of values: the Cartesian product of all lists")
    random: RandomSample | None = Field(None, description="a seeded random sample (below)")
    outputs: Annotated[SweepOutputs, BeforeValidator(_table_or_empty)] = Field(
        default_factory=SweepOutputs, description="what is kept of each case (below)")

    @field_validator("scenario", mode="before")
    @classmethod
    def _scenario(cls, v):
        if not isinstance(v, (str, dict)):
            raise ValueError("must be a name, a path or a table")
        return v

    @field_validator("base", "grid", mode="before")
    @classmethod
    def _tables(cls, v, info):
        if v and not isinstance(v, dict):
            raise ValueError("must be a table of dotted key = " + ("value" if info.field_name == "base" else "[values]"))
        return v

    @field_validator("random", mode="before")
    @classmethod
    def _random(cls, v):
        return None if v == {} else v  # an empty [random] table samples nothing

    @model_validator(mode="before")
    @classmethod
    def _empty_grid(cls, v):
        if isinstance(v, dict) and "grid" in v and isinstance(v["grid"], dict) and not v["grid"]:
            raise ValueError("grid: the [grid] table is empty: give at least one dotted key = [values], or "
                             "remove [grid] (with [random] alone)")
        return v

    @property
    def n_grid(self) -> int:
        return math.prod(len(v) for v in self.grid.values()) if self.grid else 1

    @model_validator(mode="after")
    def _size(self):
        n_grid = self.n_grid
        if n_grid > MAX_CASES:
            raise ValueError(f"grid: {' x '.join(str(len(v)) for v in self.grid.values())} = {n_grid} cases; "
                             f"the limit is {MAX_CASES} cases per sweep (split it into several sweeps)")
        if self.random is not None and self.random.n * n_grid > MAX_CASES:
            n = self.random.n
            raise ValueError(f"random.n = {n}" + (f" times {n_grid} grid cases" if self.grid else "")
                             + f" is {n * n_grid} cases; the limit is {MAX_CASES} cases per sweep")
        return self

    def cases(self) -> list[dict]:
        """The cases' overrides: the grid's product, each combined with every random sample."""
        cases = []
        if self.grid:
            keys = list(self.grid)
            cases = [dict(zip(keys, combo)) for combo in itertools.product(*(self.grid[k] for k in keys))]
        if self.random is not None:
            rng = np.random.default_rng(self.random.seed)
            samples = [{key: dist.draw(rng) for key, dist in self.random.params.items()}
                       for _ in range(self.random.n)]
            cases = [dict(c, **s) for c in (cases or [{}]) for s in samples]
        return cases or [{}]


_TABLES: dict[tuple[int | str, ...], type[BaseModel]] = {(): SweepFile, ("random",): RandomSample,
                                                         ("outputs",): SweepOutputs}


def _format_errors(exc: ValidationError, origin: str) -> str:
    """All errors on one line: ``ORIGIN: key: problem; key: problem``."""
    lines = []
    for err in exc.errors():
        loc, msg = ".".join(str(p) for p in err["loc"]), err["msg"]
        if err["type"] == "extra_forbidden":
            where = tuple(err["loc"][:-1])
            table: type[BaseModel] | None = (Distribution if where[:2] == ("random", "params") and len(where) == 3
                                             else _TABLES.get(where))
            msg = "unknown key" + (f"; allowed: {', '.join(table.model_fields)}" if table is not None else "")
        elif err["type"] == "missing" and loc == "scenario":
            msg = "give a built-in name or a scenario file"
        elif msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
            if msg.startswith("choices: "):  # Distribution's own message about its key
                loc, msg = f"{loc}.choices", msg[len("choices: "):]
        elif err["type"] == "dict_type":
            msg = "must be a table"
        msg = " ".join(msg.split())
        lines.append(f"{loc}: {msg}" if loc else msg)  # the size checks' messages name their keys
    if len(lines) > 6:
        lines = lines[:6] + [f"and {len(lines) - 6} more"]
    return f"{origin}: " + "; ".join(lines)


# ---------------------------------------------------------------------------------- reading
def load_sweep(path) -> dict:
    path = Path(path)
    doc = read_toml(path, SweepError, "sweep file")
    if not doc:
        raise SweepError(f"sweep file '{path}' is empty; give at least scenario = NAME or FILE (see cosim/sweep_file.py)")
    return parse_sweep(doc, origin=str(path), base_dir=path.parent)


def parse_sweep(doc: dict, origin: str = "sweep", base_dir: Path | None = None) -> dict:
    """Validate a sweep document; returns ``{"scenario": dict, "cases": [overrides...], ...}``."""
    from .scenario import ScenarioError, scenario_from_dict

    try:
        sw = SweepFile.model_validate(doc)
    except ValidationError as exc:
        raise SweepError(_format_errors(exc, origin)) from None
    base_doc = _scenario_doc(sw.scenario, origin, base_dir)
    for key, value in sw.base.items():
        _set_path(base_doc, key, value, f"{origin}: base.{key}")
    cases = sw.cases()
    # validate every case now: errors name the key before anything runs
    for c in cases:
        d = apply_overrides(base_doc, c, origin)
        try:
            scenario_from_dict(d, origin=f"{origin} (case {c})")
        except ScenarioError as exc:
            raise SweepError(str(exc)) from None
    return {"scenario": base_doc, "cases": cases, "case_results": bool(sw.outputs.case_results)}


def _scenario_doc(ref, origin: str, base_dir: Path | None) -> dict:
    """The scenario document ``scenario = ...`` refers to (a table, a built-in name or a file)."""
    from .scenario import SCENARIO_DIR

    if isinstance(ref, dict):
        return copy.deepcopy(ref)
    p = Path(ref)
    if not p.suffix and (SCENARIO_DIR / f"{ref}.toml").exists():
        p = SCENARIO_DIR / f"{ref}.toml"
    elif base_dir is not None and not p.is_absolute():
        p = base_dir / p
    if not p.exists():
        raise SweepError(f"{origin}: scenario: '{ref}' is neither a built-in scenario nor a file")
    doc = read_toml(p, SweepError, f"{origin}: scenario file")
    plant = doc.get("plant", {})
    fmu = plant.get("fmu") if isinstance(plant, dict) else None
    if isinstance(fmu, str) and fmu and not Path(fmu).is_absolute():
        doc["plant"]["fmu"] = str((p.parent / fmu).resolve())
    return doc


def _set_path(doc: dict, key: str, value, where: str) -> None:
    parts = key.split(".")
    if not all(parts):
        raise SweepError(f"{where}: '{key}' is not a dotted key (e.g. \"controller.order\")")
    d = doc
    for p in parts[:-1]:
        nxt = d.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise SweepError(f"{where}: '{p}' is not a table")
        d = nxt
    d[parts[-1]] = value


def apply_overrides(base: dict, overrides: dict, origin: str = "sweep") -> dict:
    d = copy.deepcopy(base)
    for key, value in overrides.items():
        _set_path(d, key, value, f"{origin}: {key}")
    return d


# ---------------------------------------------------------------------------------- case identity
@lru_cache(maxsize=None)
def project_version() -> str:
    try:
        from importlib.metadata import version

        return version("pneumo-cosim")
    except Exception:  # noqa: BLE001 - running from a source tree without installation
        import re

        text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
        m = re.search(r'^version\s*=\s*"([^"]+)"', text, re.M)
        return m.group(1) if m else "unknown"


def _file_digest(path) -> str:
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return "missing"
    return _digest_cached(str(p.resolve()), st.st_size, st.st_mtime_ns)


@lru_cache(maxsize=256)
def _digest_cached(path: str, size: int, mtime_ns: int) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@lru_cache(maxsize=1)
def _builtin_plant_digest() -> str:
    """The built-in plant FMU is built from these sources: their content is its identity."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    files = sorted((root / "fmu" / "c").glob("*.[ch]")) + [root / "fmu" / "build.py", root / "models" / "parameters.py"]
    for f in files:
        if f.exists():
            h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def case_identity(scenario_doc: dict, overrides: dict) -> dict:
    """The full resolved configuration of a case: what its result depends on."""
    doc = apply_overrides(scenario_doc, overrides)
    plant: dict = doc["plant"] if isinstance(doc.get("plant"), dict) else {}
    files = {}
    if plant.get("kind") == "fmu" and isinstance(plant.get("fmu"), str):
        files["plant.fmu"] = _file_digest(plant["fmu"])
    elif plant.get("kind", "builtin") == "builtin":
        files["builtin plant sources"] = _builtin_plant_digest()
    for name, v in (plant.get("inputs") or {}).items() if isinstance(plant.get("inputs"), dict) else ():
        if isinstance(v, dict) and isinstance(v.get("table"), str):
            files[f"plant.inputs.{name}.table"] = _file_digest(v["table"])
    return {"scenario": doc, "files": files, "version": project_version()}


def case_id(index: int, overrides: dict, scenario_doc: dict | None = None) -> str:
    """``<index>-<hash>``: the hash covers the case's full identity (:func:`case_identity`) when the
    scenario is given, else the overrides only."""
    ident = case_identity(scenario_doc, overrides) if scenario_doc is not None else overrides
    h = hashlib.sha256(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()[:12]
    return f"{index:05d}-{h}"


def case_ids(sweep: dict) -> list[str]:
    return [case_id(i, ov, sweep["scenario"]) for i, ov in enumerate(sweep["cases"])]
