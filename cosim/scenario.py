"""Scenario files: what to simulate, with which plant, controller, rates and outputs.

A scenario is a TOML document validated by the pydantic models below. Unknown keys and wrong
types are refused with the key's path in the message (``controller.order: ...``). Built-in
scenarios live in ``cosim/scenarios/*.toml`` and are run by name (``pneumo run paper-fig7``).

Example::

    name = "my-run"
    duration = 20.0
    seed = 1
    [plant]
    kind = "builtin"            # our CS FMU; or "fmu" with path and mapping; or "casadi"
    [plant.parameters]
    p_supply = 7.0e5
    [reference]
    nominal = 600               # counts
    [[reference.components]]
    kind = "sine"
    amplitude = 50              # counts
    frequency = 0.5             # Hz
    [controller]
    kind = "adaptive"           # "lead", "adaptive" (pole placement) or "mrac"
    order = 2
"""
from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from models.tomlfile import read_toml

SCENARIO_DIR = Path(__file__).with_name("scenarios")

#: bounds on the size of a run, checked before anything starts (the messages give them)
MAX_DURATION_S = 100_000.0
MAX_CONTROL_HZ = 10_000.0
MAX_FINE_RATIO = 10_000
#: controller samples of one run (duration * control_hz): memory of the reference and the recorder
MAX_CONTROLLER_SAMPLES = 5_000_000
#: recorded rows (controller samples / outputs.decimation): ~250 bytes each in memory and in results.csv
MAX_RECORDED_ROWS = 2_000_000
#: plant steps of one run (controller samples * fine_ratio): about 1 hour at 2 us per step
MAX_FINE_STEPS = 2_000_000_000


class ScenarioError(ValueError):
    """A scenario file or name is invalid; the message names the key and the fix."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, allow_inf_nan=False)


class Mapping(_Strict):
    """Names of the plant FMU's variables the master uses.

    ``input`` is driven by the master. With ``input_kind = "valve"`` it is the valve voltage and
    the master closes the analog pressure loop on output ``dp``; with ``"command"`` it is the D/A
    voltage itself (a plant that contains its own pressure loop, as the section-5 model does).
    """

    input: str = Field("u_valve", min_length=1)
    input_kind: Literal["valve", "command"] = "valve"
    beta: str = Field("beta", min_length=1)
    beta_unit: Literal["rad", "counts"] = "rad"
    dp: str | None = "dp"
    p_a: str | None = "p_a"
    p_b: str | None = "p_b"

    @field_validator("dp", "p_a", "p_b", mode="before")
    @classmethod
    def _empty_is_none(cls, v):
        return None if isinstance(v, str) and not v.strip() else v  # "" in TOML: the plant has none


Number = Union[float, list[float]]


class InputTable(_Strict):
    """A further plant input driven by a time table (CSV with a ``time`` column)."""

    table: str = Field(description="CSV file; relative paths are relative to the scenario file")
    column: str | None = Field(None, description="the table's column (default: the input's name)")
    interpolation: Literal["linear", "hold"] = "linear"


class PlantSpec(_Strict):
    """The plant.

    ``fmi_version`` and ``fmu_kind`` are honoured as given (an FMU without that version or
    interface is an error naming what it has); left out they mean FMI 2.0 Co-Simulation for the
    built-in plant and whatever the FMU offers (Co-Simulation first) for ``kind = "fmu"``.
    ``parameters`` and ``start`` take numbers, or flat row-major lists for FMI 3 arrays; FMI 3
    structural parameters go in ``start`` or ``parameters`` like any other.
    ``inputs``: every further input of the FMU (besides ``mapping.input``) keeps its start value
    unless set here to a number (held) or to ``{ table = "file.csv", column = ..., interpolation =
    "linear" | "hold" }`` (set at every fine step). ``output_limit``: a run whose mapped outputs
    exceed this magnitude (in the outputs' own units) ends as a fault, results kept.
    """

    kind: Literal["builtin", "fmu", "casadi"] = "builtin"
    fmu: str | None = Field(None, description="path to the FMU when kind = 'fmu'")
    fmi_version: Literal[2, 3] | None = None
    fmu_kind: Literal["cs", "me"] | None = None
    parameters: dict[str, Number] = Field(default_factory=dict)
    options: dict[str, Union[str, int, float]] = Field(default_factory=dict)
    start: dict[str, Number] = Field(default_factory=dict,
                                     description="start values by FMU variable name (third-party FMUs)")
    inputs: dict[str, Union[float, list[float], InputTable]] = Field(
        default_factory=dict, description="further FMU inputs: a value held, or a time table")
    mapping: Mapping = Field(default_factory=Mapping)
    stroke_counts: tuple[float, float] | None = Field(
        None, description="allowed beta range [counts]; default: the built-in plant's stroke")
    output_limit: float = Field(1e9, gt=0, description="largest magnitude of a mapped output [its unit]")
    fmu_logging: bool = Field(False, description="the FMU's debug logging (loggingOn); messages go to fmu.log")

    @model_validator(mode="after")
    def _fmu_needs_path(self):
        if self.kind == "fmu" and not self.fmu:
            raise ValueError("plant.fmu: give the path of the FMU when plant.kind = 'fmu'")
        if self.kind != "fmu":
            arrays = [k for k, v in {**self.parameters, **self.start}.items() if isinstance(v, list)]
            if arrays:
                raise ValueError(f"plant.parameters: {', '.join(arrays)}: lists are for FMI 3 array variables "
                                 "of a third-party FMU (kind = 'fmu'); the built-in plant's parameters are numbers")
            if self.inputs:
                raise ValueError("plant.inputs: the built-in plant has one input (the valve voltage); "
                                 "plant.inputs is for further inputs of a third-party FMU (kind = 'fmu')")
        if self.kind == "casadi" and (self.fmi_version is not None or self.fmu_kind is not None):
            raise ValueError("plant.fmu_kind / plant.fmi_version: the CasADi plant is no FMU; remove them")
        if self.stroke_counts is not None and not (self.stroke_counts[0] < self.stroke_counts[1]):
            raise ValueError(f"plant.stroke_counts = {list(self.stroke_counts)}: give [lowest, highest] "
                             "with lowest < highest (counts)")
        return self

    @property
    def builtin_interface(self) -> tuple[int, str]:
        """(FMI version, kind) of the built-in plant FMU: the given values, else FMI 2 CS."""
        return (self.fmi_version or 2, self.fmu_kind or "cs")


class Sine(_Strict):
    kind: Literal["sine"]
    amplitude: float
    frequency: float = Field(gt=0)
    phase: float = 0.0  # rad
    start: float = 0.0


class Step(_Strict):
    kind: Literal["step"]
    amplitude: float
    time: float = 0.0


class Ramp(_Strict):
    kind: Literal["ramp"]
    slope: float  # counts/s
    start: float = 0.0
    stop: float = math.inf

    @model_validator(mode="after")
    def _ordered(self):
        if self.stop < self.start:
            raise ValueError(f"ramp: stop = {self.stop:g} s is before start = {self.start:g} s; give stop >= start")
        return self


class Square(_Strict):
    kind: Literal["square"]
    amplitude: float
    frequency: float = Field(gt=0)
    start: float = 0.0


Component = Annotated[Union[Sine, Step, Ramp, Square], Field(discriminator="kind")]


class Reference(_Strict):
    """Desired position ``y_d(t)`` in counts: ``nominal`` plus a sum of components."""

    nominal: float = 600.0
    components: list[Component] = Field(default_factory=list, max_length=100)


class Poles(_Strict):
    wn: float = Field(2 * math.pi * 2.0, gt=0, description="dominant pair natural frequency [rad/s]")
    zeta: float = Field(0.7, gt=0)
    fast: list[float] | None = Field(None, description="remaining real z-plane poles")


class Lead(_Strict):
    crossover_hz: float = Field(2.0, gt=0)
    phase_margin_deg: float = Field(45.0, gt=0, lt=90)
    K: float | None = None
    z0: float | None = None
    p0: float | None = None
    J_hat: float | None = Field(None, gt=0, description="design model for third-party plants [V s^2/count]")
    tau: float | None = Field(None, gt=0, description="design model for third-party plants [s]")

    @model_validator(mode="after")
    def _all_or_none(self):
        given = [v is not None for v in (self.K, self.z0, self.p0)]
        if any(given) and not all(given):
            raise ValueError("controller.lead: give all of K, z0, p0 or none of them")
        return self


class ControllerSpec(_Strict):
    kind: Literal["lead", "adaptive", "mrac"] = "adaptive"
    order: int = Field(2, ge=1, le=8)
    forgetting: float = Field(0.98, gt=0, le=1)
    P0: float = Field(1e4, gt=0)
    dead_zone: float = Field(0.0, ge=0, description="RLS dead zone [counts]")
    cov_max: float | None = Field(None, gt=0)
    switch_time: float = Field(5.0, ge=0)
    u_limit: float = Field(10.0, gt=0)
    poles: Poles = Field(default_factory=Poles)
    lead: Lead = Field(default_factory=Lead)
    mrac_wn: float = Field(2 * math.pi * 1.0, gt=0)
    mrac_zeta: float = Field(0.8, gt=0)
    zero_radius: float = Field(0.95, gt=0, lt=1)
    mrac_zeta_min: float = Field(0.5, ge=0, lt=1, description="MRAC: least damping of a zero it may cancel")
    mrac_observer_pole: float = Field(0.7, ge=0, lt=1, description="MRAC: root of the observer polynomial Ao")
    estimator: Literal["rls", "robust", "bcls", "iv", "structured", "structured-ls", "structured-iv", "pem",
                       "pem-damped"] = Field(
        "rls", description="parameter estimator: 'rls' the paper's (eq. 16-17); 'robust' the recommended "
                           "quantisation-robust one (controller/estimators.py)")


class Rates(_Strict):
    control_hz: float = Field(91.0, gt=0, le=MAX_CONTROL_HZ)
    fine_ratio: int = Field(100, ge=1, le=MAX_FINE_RATIO, description="fine (analog-loop) steps per controller period")


class Sensor(_Strict):
    counts_per_rev: int = Field(4000, gt=0, le=2**40)
    encoder_mode: Literal["truncate", "round"] = "truncate"
    dac_bits: int = Field(12, ge=1, le=24)
    dac_range: float = Field(10.0, gt=0, description="D/A output range is +/- dac_range [V]")
    delay: int = Field(0, ge=0, le=5, description="computation delay in controller samples")


class Analog(_Strict):
    kp: float | None = Field(None, gt=0, description="pressure-loop gain [V/Pa]; default: plant parameter kp")
    dp_gain: float | None = Field(None, gt=0, description="Pa per D/A volt; default: dp_command_gain")
    v_sat: float = Field(10.0, gt=0, description="valve voltage limit [V]")


class Limits(_Strict):
    p_min: float = Field(2.0e4, ge=0, description="pressures below this [Pa] end the run")
    p_max: float | None = Field(None, gt=0, description="pressures above this [Pa] end the run; default 1.2 p_supply")

    @model_validator(mode="after")
    def _ordered(self):
        if self.p_max is not None and not (self.p_max > self.p_min):
            raise ValueError(f"limits: p_max = {self.p_max:g} Pa must be above p_min = {self.p_min:g} Pa")
        return self


class Outputs(_Strict):
    decimation: int = Field(1, ge=1, le=1_000_000, description="record every n-th controller sample")
    plots: bool = True
    lattice_nmax: int = Field(0, ge=0, le=10, description="offline lattice J_N up to this order (0: off)")
    lattice_step: int = Field(300, ge=1, le=MAX_CONTROLLER_SAMPLES, description="time step at which J_N is reported (Fig. 5)")
    identify_order: int = Field(0, ge=0, le=8, description="offline RLS over the run's data (Fig. 4); 0: off")
    identify_start: float = Field(0.0, ge=0, description="time from which data enter the offline fits [s]")


#: keys a timed event may set (``plant.parameters.NAME`` for any tunable plant parameter)
EVENT_KEYS = ("controller.forgetting", "controller.poles.wn", "controller.poles.zeta", "controller.estimation",
              "reference.nominal")


class Event(_Strict):
    """A change at a controller instant (the first at or after ``time``).

    ``set`` maps dotted keys to values: ``plant.parameters.NAME`` (a tunable parameter of the
    plant FMU, or of the built-in plant incl. ``kp`` / ``dp_command_gain``), ``controller.forgetting``,
    ``controller.poles.wn`` / ``controller.poles.zeta`` (the pole-placement design),
    ``controller.estimation`` (``false`` freezes the estimates, ``true`` resumes) and
    ``reference.nominal`` [counts].
    """

    time: float = Field(ge=0)
    set: dict[str, Union[float, bool]] = Field(min_length=1)

    @model_validator(mode="after")
    def _keys(self):
        for k, v in self.set.items():
            if not (k in EVENT_KEYS or (k.startswith("plant.parameters.") and len(k) > len("plant.parameters."))):
                raise ValueError(f"set.{k}: an event can set plant.parameters.NAME or one of "
                                 f"{', '.join(EVENT_KEYS)}")
            if (k == "controller.estimation") != isinstance(v, bool):
                raise ValueError(f"set.{k}: " + ("true or false" if k == "controller.estimation" else "a number"))
        return self


class Scenario(_Strict):
    name: str = "scenario"
    description: str = ""
    duration: float = Field(10.0, gt=0, le=MAX_DURATION_S)
    seed: int = Field(0, ge=0, lt=2**63)
    noise_counts: float = Field(0.0, ge=0, description="extra white sensor noise std [counts] (seeded)")
    figure: Literal["none", "fig3", "fig5", "fig6"] = "none"
    compare_nominal: list[float] = Field(
        default_factory=list, max_length=20,
        description="also run at these nominal angles [counts] (Fig. 5 compares two)")
    plant: PlantSpec = Field(default_factory=PlantSpec)
    reference: Reference = Field(default_factory=Reference)
    controller: ControllerSpec = Field(default_factory=ControllerSpec)
    rates: Rates = Field(default_factory=Rates)
    sensor: Sensor = Field(default_factory=Sensor)
    analog: Analog = Field(default_factory=Analog)
    limits: Limits = Field(default_factory=Limits)
    outputs: Outputs = Field(default_factory=Outputs)
    events: list[Event] = Field(default_factory=list, max_length=1000,
                                description="timed changes of the plant, controller or reference")
    compare_lead: bool = Field(False, description="also run with the fixed lead only and plot how each "
                                                  "recovers from the events (recovery.png)")

    @model_validator(mode="after")
    def _events_in_run(self):
        for i, ev in enumerate(self.events):
            if ev.time > self.duration:
                raise ValueError(f"events.{i}.time: {ev.time:g} s is after the end of the run "
                                 f"(duration = {self.duration:g} s)")
        if any(k.startswith("controller.") for ev in self.events for k in ev.set) and self.controller.kind != "adaptive":
            raise ValueError("events: controller.* changes need controller.kind = 'adaptive'")
        return self

    @model_validator(mode="after")
    def _size(self):
        """The work and memory of the run, estimated before it starts."""
        n = self.duration * self.rates.control_hz
        if n > MAX_CONTROLLER_SAMPLES:
            raise ValueError(
                f"duration: {self.duration:g} s at rates.control_hz = {self.rates.control_hz:g} Hz is "
                f"{n:.3g} controller samples; the limit is {MAX_CONTROLLER_SAMPLES:.0f} "
                f"(duration <= {MAX_CONTROLLER_SAMPLES / self.rates.control_hz:.6g} s)")
        rows = n / self.outputs.decimation
        if rows > MAX_RECORDED_ROWS:
            raise ValueError(
                f"outputs.decimation: {n:.3g} controller samples with decimation = {self.outputs.decimation} "
                f"record {rows:.3g} rows; the limit is {MAX_RECORDED_ROWS:.0f} "
                f"(set decimation >= {math.ceil(n / MAX_RECORDED_ROWS)} or shorten the run)")
        steps = n * self.rates.fine_ratio
        if steps > MAX_FINE_STEPS:
            raise ValueError(
                f"rates.fine_ratio: {n:.3g} controller samples x fine_ratio = {self.rates.fine_ratio} is "
                f"{steps:.3g} plant steps; the limit is {MAX_FINE_STEPS:.2g} (lower fine_ratio or the duration)")
        return self

    @property
    def Ts(self) -> float:
        return 1.0 / self.rates.control_hz

    def nyquist_warnings(self) -> list[str]:
        """Reference components at or above the controller's Nyquist frequency.

        The reference is sampled at the controller instants only, so such a component is seen as
        its alias (the paper's 50 Hz at 91 Hz sampling is indistinguishable from -41 Hz).
        """
        fny = 0.5 * self.rates.control_hz
        out = []
        for c in self.reference.components:
            f = getattr(c, "frequency", None)
            if f is not None and f >= fny:
                alias = abs(f - self.rates.control_hz * round(f / self.rates.control_hz))
                out.append(
                    f"reference component at {f:g} Hz is above the Nyquist limit {fny:g} Hz of "
                    f"{self.rates.control_hz:g} Hz sampling: the controller sees it as {alias:g} Hz"
                )
        return out


def _format_errors(exc: ValidationError, origin: str) -> str:
    """All errors on one line: ``FILE: invalid scenario: key: problem; key: problem``."""
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"] if not (isinstance(p, str) and p in ("sine", "step", "ramp", "square")))
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key (check the spelling; see cosim/scenario.py for the keys)"
        elif err["type"] == "finite_number":
            msg = "must be a finite number (not inf or nan)"
        elif msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        msg = " ".join(msg.split())
        lines.append(f"{loc or '(top level)'}: {msg}")
    if len(lines) > 6:
        lines = lines[:6] + [f"and {len(lines) - 6} more"]
    return f"{origin}: invalid scenario: " + "; ".join(lines)


def scenario_from_dict(doc: dict, origin: str = "scenario") -> Scenario:
    try:
        sc = Scenario.model_validate(doc)
    except ValidationError as exc:
        raise ScenarioError(_format_errors(exc, origin)) from None
    return sc


def builtin_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def resolve_paths(spec: PlantSpec, base: Path) -> None:
    """Make the FMU and time-table paths of ``spec`` absolute, relative to ``base``."""
    if spec.kind == "fmu" and not Path(spec.fmu).is_absolute():
        spec.fmu = str((base / spec.fmu).resolve())
    for v in spec.inputs.values():
        if isinstance(v, InputTable) and not Path(v.table).is_absolute():
            v.table = str((base / v.table).resolve())


def load_scenario(name_or_path: str) -> Scenario:
    """A built-in scenario by name, or a scenario TOML file."""
    path = Path(name_or_path)
    if not path.suffix and (SCENARIO_DIR / f"{name_or_path}.toml").exists():
        path = SCENARIO_DIR / f"{name_or_path}.toml"
    if not path.exists():
        raise ScenarioError(
            f"'{name_or_path}' is neither a scenario file nor a built-in scenario "
            f"(built-ins: {', '.join(builtin_names())}; list them with 'pneumo scenarios')"
        )
    doc = read_toml(path, ScenarioError, "scenario file")
    if not doc:
        raise ScenarioError(f"scenario file '{path}' is empty; give at least a name and a duration "
                            "(copy one of cosim/scenarios/*.toml)")
    sc = scenario_from_dict(doc, origin=str(path))
    resolve_paths(sc.plant, path.parent)
    for w in sc.nyquist_warnings():
        warnings.warn(w, stacklevel=2)
    return sc
