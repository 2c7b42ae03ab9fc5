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

import math
import warnings
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError, field_validator, model_validator

from common.constants import CONTROL_RATE_HZ, COUNTS_PER_REV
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


#: strict scalars, field by field: a TOML string ("600") is no number and 1 is no boolean; an
#: integer is a number (600 for 600.0). Lists and tables stay lax (a TOML array is a tuple's value).
Float = Annotated[float, Strict()]
Int = Annotated[int, Strict()]
Bool = Annotated[bool, Strict()]


def _made(kind):
    """``kind()`` as a default factory that is a plain Python function. Building a model class,
    pydantic reads each factory's signature (does it take the validated data?): for ``dict``,
    ``list`` (the tokenizer's regular expressions of ``inspect``) or a model class (its generated
    signature) that costs ~1 ms each, ~20 ms of every import of this module."""
    def factory():
        return kind()

    factory.__qualname__ = factory.__name__ = f"new_{kind.__name__}"
    return factory


class _Strict(BaseModel):
    # strict: "600" is not a number and "false" not a boolean (TOML has both types); ints pass as floats
    model_config = ConfigDict(extra="forbid", validate_assignment=True, allow_inf_nan=False, strict=True)


class Mapping(_Strict):
    """Names of the plant FMU's variables the master uses.

    ``input`` is driven by the master. With ``input_kind = "valve"`` it is the valve voltage and
    the master closes the analog pressure loop on output ``dp``; with ``"command"`` it is the D/A
    voltage itself (a plant that contains its own pressure loop, as the section-5 model does).
    """

    input: str = Field("u_valve", description='the FMU input the master drives; "" for a plant without '
                       "inputs (linearisation only: a run needs an input)")
    input_kind: Literal["valve", "command"] = Field(
        "valve", description="'valve': valve voltage, the master closes the pressure loop on dp; "
                             "'command': the D/A voltage itself")
    beta: str = Field("beta", min_length=1, description="the FMU output that is the arm angle")
    beta_unit: Literal["rad", "counts"] = Field("rad", description="unit of the beta output")
    dp: str | None = Field("dp", description="the FMU output that is p_a - p_b [Pa]; \"\": none")
    p_a: str | None = Field("p_a", description="the FMU output that is chamber A's pressure [Pa]; \"\": none")
    p_b: str | None = Field("p_b", description="the FMU output that is chamber B's pressure [Pa]; \"\": none")

    @field_validator("dp", "p_a", "p_b", mode="before")
    @classmethod
    def _empty_is_none(cls, v):
        return None if isinstance(v, str) and not v.strip() else v  # "" in TOML: the plant has none


Number = Union[Float, list[Float]]


class InputTable(_Strict):
    """A further plant input driven by a time table (CSV with a ``time`` column)."""

    table: str = Field(description="CSV file; relative paths are relative to the scenario file")
    column: str | None = Field(None, description="the table's column (default: the input's name)")
    interpolation: Literal["linear", "hold"] = Field("linear", description="between rows: 'linear' or 'hold' "
                                                                            "(the last row's value)")
    short: Literal["warn", "error"] = Field(
        "warn", description="a table that ends before the run: its last row is held and the summary warns "
                            "('warn'), or the run is refused ('error')")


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

    kind: Literal["builtin", "fmu", "casadi"] = Field(
        "builtin", description="'builtin': the plant FMU built from models/; 'fmu': a third-party FMU; "
                               "'casadi': the CasADi model integrated directly")
    fmu: str | None = Field(None, description="path to the FMU when kind = 'fmu' (relative to the scenario file)")
    fmi_version: Literal[2, 3] | None = Field(None, description="FMI version to use; default: the built-in "
                                                                "plant's 2, or what the FMU offers")
    fmu_kind: Literal["cs", "me"] | None = Field(None, description="interface: 'cs' Co-Simulation, 'me' Model "
                                                                   "Exchange; default: CS when offered")
    parameters: dict[str, Number] = Field(default_factory=_made(dict), description="parameter values by name "
                                          "(models/parameters.py units for the built-in plant; 'pneumo params')")
    options: dict[str, Union[str, int, float]] = Field(default_factory=_made(dict), description="model options of the "
                                                       "built-in plant: thermo, spool_order ('pneumo params')")
    start: dict[str, Number] = Field(default_factory=_made(dict),
                                     description="start values by FMU variable name (third-party FMUs)")
    inputs: dict[str, Union[float, list[float], InputTable]] = Field(
        default_factory=_made(dict), description="further FMU inputs: a value held, or a time table")
    mapping: Mapping = Field(default_factory=_made(Mapping), description="the FMU's variables the master uses (below)")
    stroke_counts: tuple[Float, Float] | None = Field(
        None, strict=False, description="allowed beta range [counts]; default: the built-in plant's stroke")
    output_limit: Float = Field(1e9, gt=0, description="largest magnitude of a mapped output [its unit]")
    fmu_logging: Bool = Field(False, description="the FMU's debug logging (loggingOn); messages go to fmu.log")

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
    """``amplitude * sin(2 pi frequency (t - start) + phase)`` from ``start`` on."""

    kind: Literal["sine"] = Field(description="component type")
    amplitude: Float = Field(description="amplitude [counts]")
    frequency: Float = Field(gt=0, description="frequency [Hz]")
    phase: Float = Field(0.0, description="phase at start [rad]")
    start: Float = Field(0.0, description="time it starts [s]")


class Step(_Strict):
    """``amplitude`` from ``time`` on."""

    kind: Literal["step"] = Field(description="component type")
    amplitude: Float = Field(description="height [counts]")
    time: Float = Field(0.0, description="time of the step [s]")


class Ramp(_Strict):
    """``slope * (t - start)`` between ``start`` and ``stop``, held after ``stop``."""

    kind: Literal["ramp"] = Field(description="component type")
    slope: Float = Field(description="slope [counts/s]")
    start: Float = Field(0.0, description="time it starts [s]")
    stop: Float = Field(math.inf, description="time it stops rising [s]")

    @model_validator(mode="after")
    def _ordered(self):
        if self.stop < self.start:
            raise ValueError(f"ramp: stop = {self.stop:g} s is before start = {self.start:g} s; give stop >= start")
        return self


class Square(_Strict):
    """A square wave of +/- ``amplitude`` from ``start`` on."""

    kind: Literal["square"] = Field(description="component type")
    amplitude: Float = Field(description="amplitude [counts]")
    frequency: Float = Field(gt=0, description="frequency [Hz]")
    start: Float = Field(0.0, description="time it starts [s]")


Component = Annotated[Union[Sine, Step, Ramp, Square], Field(discriminator="kind")]


class Reference(_Strict):
    """Desired position ``y_d(t)`` in counts: ``nominal`` plus a sum of components."""

    nominal: Float = Field(600.0, description="nominal angle beta [counts] (midstroke: 600)")
    components: list[Component] = Field(default_factory=_made(list), max_length=100,
                                        description="added to nominal: sine, step, ramp, square (below)")


class Poles(_Strict):
    """Desired closed-loop poles of the pole-placement design."""

    wn: Float = Field(2 * math.pi * 2.0, gt=0, description="dominant pair natural frequency [rad/s]")
    zeta: Float = Field(0.7, gt=0, description="dominant pair damping ratio")
    fast: list[Float] | None = Field(None, description="remaining real z-plane poles; default: at the origin")


class Lead(_Strict):
    """The lead compensator used before the switch (and by lead-only runs): designed for
    ``crossover_hz`` and ``phase_margin_deg``, or given as ``K (1 - z0 q^-1) / (1 - p0 q^-1)``."""

    crossover_hz: Float = Field(2.0, gt=0, description="design crossover frequency [Hz]")
    phase_margin_deg: Float = Field(45.0, gt=0, lt=90, description="design phase margin [deg]")
    K: Float | None = Field(None, description="gain [V/count] (with z0, p0: no design)")
    z0: Float | None = Field(None, description="zero (z-plane)")
    p0: Float | None = Field(None, description="pole (z-plane)")
    J_hat: Float | None = Field(None, gt=0, description="design model for third-party plants [V s^2/count]")
    tau: Float | None = Field(None, gt=0, description="design model for third-party plants [s]")

    @model_validator(mode="after")
    def _all_or_none(self):
        given = [v is not None for v in (self.K, self.z0, self.p0)]
        if any(given) and not all(given):
            raise ValueError("controller.lead: give all of K, z0, p0 or none of them")
        return self


class ControllerSpec(_Strict):
    """The digital controller: the lead until ``switch_time``, then the adaptive design."""

    kind: Literal["lead", "adaptive", "mrac"] = Field(
        "adaptive", description="'lead' only, 'adaptive' pole placement (eq. 12-17) or 'mrac'")
    order: Int = Field(2, ge=1, le=8, description="order n of the ARMA model (eq. 13)")
    forgetting: Float = Field(0.98, gt=0, le=1, description="RLS forgetting factor lambda (eq. 16-17)")
    P0: Float = Field(1e4, gt=0, description="initial RLS covariance P(0) = P0 I")
    dead_zone: Float = Field(0.0, ge=0, description="RLS dead zone [counts]")
    cov_max: Float | None = Field(None, gt=0, description="bound on trace(P); default: none")
    switch_time: Float = Field(5.0, ge=0, description="time the adaptive controller takes over from the lead [s]")
    u_limit: Float = Field(10.0, gt=0, description="limit of the controller output [V]")
    poles: Poles = Field(default_factory=_made(Poles), description="desired closed-loop poles (below)")
    lead: Lead = Field(default_factory=_made(Lead), description="the lead used before the switch (below)")
    mrac_wn: Float = Field(2 * math.pi * 1.0, gt=0, description="MRAC: reference model natural frequency [rad/s]")
    mrac_zeta: Float = Field(0.8, gt=0, description="MRAC: reference model damping ratio")
    zero_radius: Float = Field(0.95, gt=0, lt=1, description="MRAC: largest |z| of a zero it may cancel")
    mrac_zeta_min: Float = Field(0.5, ge=0, lt=1, description="MRAC: least damping of a zero it may cancel")
    mrac_observer_pole: Float = Field(0.7, ge=0, lt=1, description="MRAC: root of the observer polynomial Ao")
    estimator: Literal["rls", "robust", "bcls", "iv", "structured", "structured-ls", "structured-iv", "pem",
                       "pem-damped"] = Field(
        "rls", description="parameter estimator: 'rls' the paper's (eq. 16-17); 'robust' the recommended "
                           "quantisation-robust one (controller/estimators.py)")


class Rates(_Strict):
    control_hz: Float = Field(CONTROL_RATE_HZ, gt=0, le=MAX_CONTROL_HZ, description="controller sampling rate [Hz]")
    fine_ratio: Int = Field(100, ge=1, le=MAX_FINE_RATIO, description="fine (analog-loop) steps per controller period")


class Sensor(_Strict):
    counts_per_rev: Int = Field(COUNTS_PER_REV, gt=0, le=2**40, description="encoder resolution [counts/rev]")
    encoder_mode: Literal["truncate", "round"] = Field("truncate", description="angle to counts: 'truncate' "
                                                                               "(the paper's encoder) or 'round'")
    dac_bits: Int = Field(12, ge=1, le=24, description="D/A converter resolution [bits]")
    dac_range: Float = Field(10.0, gt=0, description="D/A output range is +/- dac_range [V]")
    delay: Int = Field(0, ge=0, le=5, description="computation delay [controller samples]")


class Analog(_Strict):
    kp: Float | None = Field(None, gt=0, description="pressure-loop gain [V/Pa]; default: plant parameter kp")
    dp_gain: Float | None = Field(None, gt=0, description="pressure command per D/A volt [Pa/V]; default: "
                                                          "plant parameter dp_command_gain")
    v_sat: Float = Field(10.0, gt=0, description="valve voltage limit [V]")


class Limits(_Strict):
    p_min: Float = Field(2.0e4, ge=0, description="pressures below this [Pa] end the run")
    p_max: Float | None = Field(None, gt=0, description="pressures above this [Pa] end the run; default 1.2 p_supply")

    @model_validator(mode="after")
    def _ordered(self):
        if self.p_max is not None and not (self.p_max > self.p_min):
            raise ValueError(f"limits: p_max = {self.p_max:g} Pa must be above p_min = {self.p_min:g} Pa")
        return self


class Outputs(_Strict):
    decimation: Int = Field(1, ge=1, le=1_000_000, description="record every n-th controller sample")
    plots: Bool = Field(True, description="write the PNG figures")
    lattice_nmax: Int = Field(0, ge=0, le=10, description="offline lattice J_N up to this order (0: off)")
    lattice_step: Int = Field(300, ge=1, le=MAX_CONTROLLER_SAMPLES,
                              description="time step at which J_N is reported (Fig. 5) [controller samples]")
    identify_order: Int = Field(0, ge=0, le=8, description="offline RLS over the run's data (Fig. 4); 0: off")
    identify_start: Float = Field(0.0, ge=0, description="time from which data enter the offline fits [s]")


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

    time: Float = Field(ge=0, description="when it applies [s]")
    set: dict[str, Union[Float, Bool]] = Field(min_length=1, description="dotted key = value (the keys above)")

    @field_validator("set", mode="before")
    @classmethod
    def _typed_values(cls, v):
        """One plain message for a quoted value (instead of one per member of the union)."""
        for k, x in (v.items() if isinstance(v, dict) else ()):
            if not isinstance(x, (bool, int, float)):
                raise ValueError(f"{k} = {x!r}: give a number or true/false, without quotes")
        return v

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
    name: str = Field("scenario", description="name in titles and summaries")
    description: str = Field("", description="one line for 'pneumo scenarios'")
    duration: Float = Field(10.0, gt=0, le=MAX_DURATION_S, description="simulated time [s]")
    seed: Int = Field(0, ge=0, lt=2**63, description="random seed (sensor noise, random components)")
    noise_counts: Float = Field(0.0, ge=0, description="extra white sensor noise std [counts] (seeded)")
    figure: Literal["none", "fig3", "fig5", "fig6"] = Field("none", description="the paper figure whose layout "
                                                                               "the plots follow")
    compare_nominal: list[Float] = Field(
        default_factory=_made(list), max_length=20,
        description="also run at these nominal angles [counts] (Fig. 5 compares two)")
    plant: PlantSpec = Field(default_factory=_made(PlantSpec), description="the plant")
    reference: Reference = Field(default_factory=_made(Reference), description="the desired position")
    controller: ControllerSpec = Field(default_factory=_made(ControllerSpec), description="the digital controller")
    rates: Rates = Field(default_factory=_made(Rates), description="sampling rates")
    sensor: Sensor = Field(default_factory=_made(Sensor), description="encoder and D/A converter")
    analog: Analog = Field(default_factory=_made(Analog), description="the analog pressure loop (eq. 8)")
    limits: Limits = Field(default_factory=_made(Limits), description="pressures that end a run as a fault")
    outputs: Outputs = Field(default_factory=_made(Outputs), description="what is recorded and written")
    events: list[Event] = Field(default_factory=_made(list), max_length=1000,
                                description="timed changes of the plant, controller or reference")
    compare_lead: Bool = Field(False, description="also run with the fixed lead only and plot how each "
                                                  "recovers from the events (recovery.png)")
    timeout: float | None = Field(None, gt=0, description="wall-clock limit of one run [s] (the plant then runs in "
                                                        "a child process that is stopped at the limit); none: no limit")

    @model_validator(mode="after")
    def _events_in_run(self):
        for i, ev in enumerate(self.events):
            if ev.time > self.duration:
                raise ValueError(f"events.{i}.time: {ev.time:g} s is after the end of the run "
                                 f"(duration = {self.duration:g} s)")
        if any(k.startswith("controller.") for ev in self.events for k in ev.set) and self.controller.kind != "adaptive":
            raise ValueError("events: controller.* changes need controller.kind = 'adaptive'")
        self._event_values()
        return self

    def _event_values(self) -> None:
        """An event's value is checked now, not when the run reaches it: the ranges of the keys it
        sets (those of ``[controller]``; for the built-in plant the parameter's own range). A
        third-party FMU's parameters are checked against its declared range when the plant opens."""
        ranges = {"controller.forgetting": (0.0, 1.0, "in (0, 1]"), "controller.poles.wn": (0.0, math.inf, "> 0"),
                  "controller.poles.zeta": (0.0, math.inf, "> 0")}
        for i, ev in enumerate(self.events):
            for k, v in ev.set.items():
                if k in ranges:
                    lo, hi, text = ranges[k]
                    if not (lo < v <= hi):
                        raise ValueError(f"events.{i}.set.{k} = {v:g}: must be {text}")
                elif k.startswith("plant.parameters.") and self.plant.kind in ("builtin", "casadi"):
                    from models.parameters import PLANT_PARAMETERS, ParameterSet

                    name = k[len("plant.parameters."):]
                    if name not in {p.name for p in PLANT_PARAMETERS} and name not in ("kp", "dp_command_gain"):
                        continue  # the unknown name is reported with the list of names at set-up
                    try:
                        ParameterSet.paper().with_overrides({**self.plant.parameters, name: v}, **self.plant.options)
                    except (ValueError, TypeError) as exc:
                        raise ValueError(f"events.{i}.set.{k} = {v!r}: {exc}") from None

    @model_validator(mode="after")
    def _cross_fields(self):
        """Values that are valid alone but not together (listed in the README's reference)."""
        Ts = 1.0 / self.rates.control_hz
        if self.duration < 2 * Ts:
            raise ValueError(f"duration: {self.duration:g} s is shorter than two controller samples "
                             f"(2 x 1/{self.rates.control_hz:g} Hz = {2 * Ts:.4g} s): there is nothing to judge")
        if self.outputs.identify_start >= self.duration:
            raise ValueError(f"outputs.identify_start: {self.outputs.identify_start:g} s is not before the end of the "
                             f"run (duration = {self.duration:g} s): the offline fit would have no data")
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
        """The controller's sampling interval [s]: ``1 / rates.control_hz``."""
        return 1.0 / self.rates.control_hz

    def consistency_warnings(self) -> list[str]:
        """Settings that make sense only in a smoke test: warned about when the scenario loads.

        A switch at or after the end is not refused: short runs of the paper's adaptive
        scenarios (sweeps, tests) are common, and their lead-only phase is a valid result.

        Returns
        -------
        list of str
            One sentence per such setting (empty when there is none).
        """
        c = self.controller
        if c.kind != "lead" and c.switch_time >= self.duration:
            return [f"controller.switch_time = {c.switch_time:g} s is not before the end of the run (duration = "
                    f"{self.duration:g} s): the {c.kind} controller never takes over and the run is judged on its "
                    "lead-only phase"]
        return []

    def nyquist_warnings(self) -> list[str]:
        """Reference components at or above the controller's Nyquist frequency.

        The reference is sampled at the controller instants only, so such a component is seen as
        its alias (the paper's 50 Hz at 91 Hz sampling is indistinguishable from -41 Hz).

        Returns
        -------
        list of str
            One warning per such component, naming its frequency and alias [Hz].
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


def shortened(sc: Scenario, duration: float) -> Scenario:
    """A copy of ``sc`` that ends at ``duration`` (a smoke test, ``pneumo demo --quick``): the
    events after the new end are dropped (and with them the lead comparison of the recovery)."""
    if sc.duration <= duration:
        return sc.model_copy(deep=True)
    doc = sc.model_dump()
    doc["duration"] = duration
    doc["events"] = [e for e in doc["events"] if e["time"] <= duration]
    if not doc["events"]:
        doc["compare_lead"] = False
    return Scenario.model_validate(doc)


def _format_errors(exc: ValidationError, origin: str) -> str:
    """All errors on one line: ``FILE: invalid scenario: key: problem; key: problem``."""
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"] if not (isinstance(p, str) and p in ("sine", "step", "ramp", "square")))
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key (check the spelling; docs/reference.md lists the keys)"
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
    if spec.kind == "fmu" and spec.fmu is not None and not Path(spec.fmu).is_absolute():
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
    for w in sc.nyquist_warnings() + sc.consistency_warnings():
        warnings.warn(w, stacklevel=2)
    return sc
