"""The co-simulation master: plant FMU at the fine rate, analog pressure loop at every fine step,
digital controller at the controller rate (91 Hz).

Timing (``T`` = controller period, ``h = T / fine_ratio``; controller instant ``j`` at ``t_j = j T``)
-----------------------------------------------------------------------------------------------
1. At ``t_j`` the master reads the plant outputs ``y(t_j)`` (returned by the FMU's last ``doStep``).
   The encoder samples ``beta(t_j)`` and truncates it to whole counts (the paper's HCTL 2000).
2. The controller computes ``u_j`` from ``beta_counts(t_j)`` and ``y_d(t_j)`` at once (the
   paper's step (c) takes ~1 ms of the 11 ms period; it is idealised as instantaneous). With
   ``sensor.delay = d`` the D/A outputs ``u_{j-d}`` instead (a computation delay of d samples).
3. The D/A quantises to 12 bits and holds the voltage until ``t_{j+1}`` (zero-order hold); the
   pressure command is ``dp_d = dp_gain * u``.
4. Analog pressure loop (eq. 8), at every fine step ``k`` on ``[t_k, t_k + h)``: the valve voltage
   ``v_k = sat(kp (dp_d - dp(t_k)))`` uses the pressure difference at the start of the step and is
   held by the FMU over the step: a sample-and-hold of the analog loop, i.e. a delay of one fine
   step (0.11 ms at 9.1 kHz, against a pressure-loop time constant of 3-15 ms).
5. The RLS estimator inside the adaptive controller pairs ``y(t_j)`` with the regressor built
   from ``y(t_{j-1}), ...`` and the controller's own outputs ``u_{j-1}, ...`` (eq. 14): the
   one-sample delay of the ARMA model ``b_0 = 0`` (eq. 13) is the ZOH of step 3.

The compiled period loop (:mod:`cosim.period_loop`) does steps 1-4 for the common case (the
adaptive controller with the paper's RLS on an FMU plant) in the same floating-point order; the
Python code here is its oracle and runs everything else.

Faults end the run with a message: an FMU call that fails or returns NaN, ``beta`` leaving the
stroke, pressures outside ``[limits.p_min, limits.p_max]``. Everything recorded up to the fault is
kept and written.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from controller import DAC, Delay, Encoder

from .controllers import LeadOnly  # noqa: F401 - its former home
from .fine_stepping import FINE_CHUNK, FineStepper  # noqa: F401 - FINE_CHUNK: its former home
from .period_loop import CHUNK, PN_PERIOD_AT_CHECK, PN_PERIOD_DONE, PN_PERIOD_NONFINITE_U, PeriodLoop, period_loop_for
from .protocols import Controller, Plant
from .recorder import Recorder
from .result import Design, Offline, Profile, RunResult, RunStatus
from .run_record import RunRecorder
from .scenario import Scenario

if TYPE_CHECKING:
    from fmu.loader import FmuPlant
    from models.parameters import ParameterSet


@dataclass
class _Loop:
    """What the controller instants of one run share (see :meth:`Master._loop_settings`)."""

    yref: np.ndarray
    enc: Encoder
    dac: DAC
    delay: Delay | None
    noise: np.ndarray | None
    beta_scale: float
    kp: float | None
    G: float | None
    lo: float
    hi: float
    p_min: float
    p_max: float
    limit: float
    i_dp: int | None
    sched_j: int | None
    mv: dict                    # the master's values timed events change (kp, G, nominal)
    decimation: int = 1         # outputs.decimation: a row every decimation-th instant
    n_events: int = 0


class Master:
    """Configure with a :class:`~cosim.scenario.Scenario`, then :meth:`setup`, then :meth:`run`."""

    #: the compiled controller instants (:mod:`cosim.period_loop`) where a run allows them;
    #: ``False``: the Python loop (the oracle of tests/test_period_loop.py)
    period_loop = True

    def __init__(self, scenario: Scenario, plant: Plant | None = None, native: bool = True,
                 plant_cache: dict | None = None, fmu_log=None, recorder_class: type[Recorder] = Recorder):
        """``plant``: an already opened plant object (uniform interface) to use instead of the
        scenario's ``[plant]`` (tests, embedding); its start values come from ``plant.start``.
        ``fmu_log``: a file that receives the plant FMU's log messages (kept in memory anyway).
        ``recorder_class``: what holds the recorded rows (the isolation's child: a file the parent
        reads)."""
        self.sc = scenario
        self.fmu_log = fmu_log
        self.recorder_class = recorder_class
        self._given_plant = plant
        self.native = native  # compiled fine loop for CS FMUs (bit-identical to the Python loop)
        # FMU path -> [opened FmuPlant, names of parameters set by earlier runs]: a sweep worker
        # extracts and instantiates each FMU once and resets it between cases.
        self.plant_cache = plant_cache
        # a plant from plant_cache: (it, the values to reset it with)
        self._reuse: tuple[FmuPlant, dict] | None = None
        self._ready = False

    # ------------------------------------------------------------------ setup
    def setup(self) -> "Master":
        from models.parameters import ParameterSet

        sc = self.sc
        spec = sc.plant
        self.design = Design()
        self.params: ParameterSet | None = None
        if spec.kind in ("builtin", "casadi"):
            self.params = ParameterSet.paper().with_overrides(spec.parameters, **spec.options)
        self.plant, self.start_values = self._open_plant()
        try:
            self._setup_rest()
        except BaseException:
            if self._given_plant is None:
                self._release(self.plant, failed=True)  # no extracted FMU left behind
            raise
        self._ready = True
        return self

    def close(self) -> None:
        """Close the plant :meth:`setup` opened, without a run (a plant cache drops it as well):
        for callers that only want the set-up's values (``start_values``, :meth:`fmu_parameters`).
        """
        self._release(self.plant, failed=True)

    def _setup_rest(self) -> None:
        from . import plant_mapping as pm
        from .events import EventSchedule

        sc = self.sc
        self.plant_info = pm.plant_info(self.plant, sc.plant.kind)
        self.input_warnings: list[str] = []
        self.tables = pm.further_inputs(self.plant, sc.plant, self.start_values, sc.duration, self.input_warnings)
        self.valve_input = sc.plant.mapping.input_kind == "valve"
        pm.check_mapping(self.plant, sc.plant.mapping, self.valve_input, self.start_values)
        self.out_names, self.i_pa, self.i_pb = pm.mapped_outputs(self.plant, sc.plant.mapping, self.valve_input)
        self.controller = self._make_controller()
        self.schedule = EventSchedule(sc)
        self.schedule.check(self.plant, self.controller, self.params)

    def _open_plant(self) -> tuple[Plant, dict]:
        spec = self.sc.plant
        if self._given_plant is not None:
            return self._given_plant, dict(spec.start)
        if spec.kind == "casadi":
            from .plants import CasadiPlant

            assert self.params is not None  # setup(): the built-in and CasADi plants have them
            return CasadiPlant(self.params), self._trim_start()
        from fmu.loader import FmuPlant

        path: str | Path
        kind: str | None
        version: int | None
        if spec.kind == "builtin":
            from fmu.build import build_fmu
            from models.parameters import ParameterSet

            # Build with default values (cached per structure); set the overrides at run time.
            version, kind = spec.builtin_interface
            path = build_fmu(version, kind, ParameterSet.paper().with_overrides(None, **spec.options))
            start = {f"{k}_start": v for k, v in self._trim_start().items()}
        else:
            assert spec.fmu is not None  # PlantSpec: kind = "fmu" needs the path
            path, start = spec.fmu, dict(spec.start)
            kind, version = spec.fmu_kind, spec.fmi_version
        key = f"{path}|{kind}|{version}"
        fmu_params = self.fmu_parameters()
        if self.plant_cache is not None and key in self.plant_cache:
            plant, touched = self.plant_cache[key]
            info = plant.info["parameters"]
            # parameters an earlier case changed go back to their start values first
            reset = {n: info[n]["start"] for n in touched if n in info}
            reset.update(fmu_params)
            touched.update(fmu_params)
            self._reuse = (plant, reset)
            return plant, start
        # the built-in FMU's modelDescription.xml is ours, checked against the FMI schema by
        # tests/test_fmu_build.py: not again at every run (loading the schema: ~20 ms CPU)
        plant = FmuPlant.open(path, instance_name="plant", kind=kind, fmi_version=version,
                              validate=spec.kind != "builtin",
                              log=self.fmu_log if self.plant_cache is None else None, logging_on=spec.fmu_logging)
        if fmu_params:
            try:
                plant.set_parameters(fmu_params)
            except ValueError as exc:
                plant.close()
                raise ValueError(f"plant.parameters: {exc}") from None
        if self.plant_cache is not None:
            self.plant_cache[key] = (plant, set(fmu_params))
        return plant, start

    def fmu_parameters(self) -> dict:
        """``plant.parameters`` that go to the FMU: for the built-in plant only the plant's own;
        the controller settings among them (kp, dp_command_gain, control_rate) stay with the master.

        Returns
        -------
        dict
            Parameter name -> value [SI] (the scenario's, not the FMU's defaults).
        """
        spec = self.sc.plant
        if spec.kind != "builtin":
            return dict(spec.parameters)
        from models.parameters import PLANT_PARAMETERS

        plant_names = {p.name for p in PLANT_PARAMETERS}
        return {k: v for k, v in spec.parameters.items() if k in plant_names}

    def _trim_start(self) -> dict:
        from models.trim import find_trim

        tr = find_trim(self.sc.reference.nominal, self.params)
        self.trim = tr
        self.design["trim_u_V"] = tr.u
        self.design["trim_dp_Pa"] = tr.dp
        return dict(tr.x_si)

    def _make_controller(self) -> Controller:
        from .controllers import make_controller

        return make_controller(self.sc, self.params, self.design)

    # ------------------------------------------------------------------ helpers
    def reference(self, t: np.ndarray) -> np.ndarray:
        """``y_d(t)`` in counts at the controller instants ``t``."""
        ref = self.sc.reference
        y = np.full_like(t, ref.nominal, dtype=float)
        for c in ref.components:
            if c.kind == "sine":
                y += np.where(t >= c.start, c.amplitude * np.sin(2 * np.pi * c.frequency * (t - c.start) + c.phase), 0.0)
            elif c.kind == "square":
                y += np.where(t >= c.start, c.amplitude * np.sign(np.sin(2 * np.pi * c.frequency * (t - c.start)) + 1e-300), 0.0)
            elif c.kind == "step":
                y += np.where(t >= c.time, c.amplitude, 0.0)
            elif c.kind == "ramp":
                y += c.slope * (np.clip(t, c.start, c.stop) - c.start)
        return y

    # ------------------------------------------------------------------ run
    def run(self, progress: bool = False, profile: bool = False, radii_later: bool = False) -> RunResult:
        """Run the scenario; faults end it with everything recorded so far kept.

        ``radii_later``: the frozen-time radii of the last rows (the ``id_*radius`` columns) are
        left to the recorder's :meth:`~cosim.recorder.Recorder.complete`
        (:meth:`cosim.run_record.RunRecorder.finish`): for a caller that has something to do with
        the other columns first (``pneumo run``: hand the figures to its plot process)."""
        # A diverging third-party plant is ended by plant.output_limit; overflow on the way there
        # must not print numpy warnings over the progress bar.
        with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
            return self._run(progress, profile, radii_later)

    def _run(self, progress: bool, profile: bool, radii_later: bool = False) -> RunResult:
        """Per controller instant: :meth:`_sample` (encoder, events, controller, D/A, recording,
        limits), then :meth:`_advance` (the plant over the period, :class:`FineStepper`). Where
        the run allows it (:func:`cosim.period_loop.period_loop_for`) the compiled period loop does
        both for up to ``CHUNK`` instants per call, the same numbers; the instants it does not
        start (a timed event due, a check that faults) run here."""
        if not self._ready:
            self.setup()
        sc = self.sc
        Ts = sc.Ts
        n_ctrl = int(round(sc.duration / Ts))
        rec = RunRecorder(sc.controller, self.controller, n_ctrl // sc.outputs.decimation + 2, self.recorder_class)
        lp = self._loop_settings(n_ctrl)
        plant = self.plant
        y, stepper = self._start_plant(lp)
        prof = Profile(plant_s=0.0, controller_s=0.0) if profile else None
        status: RunStatus = "ok"
        message, fault_t = "", None
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=n_ctrl, desc=sc.name, unit="T", leave=False, mininterval=0.5)
        wall0 = time.perf_counter()
        j = 0
        sample, advance = self._sample, self._advance

        def instant(j: int, y):
            """Controller instant ``j`` in Python, then the plant over its period: the outputs at
            the next instant (None after the last instant)."""
            t = j * Ts
            # the outputs as Python floats: the sample's scalar reads and tests are cheaper on them
            cmd = sample(lp, j, t, y.tolist() if hasattr(y, "tolist") else list(y), stepper.v, rec, prof)
            if j == n_ctrl:
                return None
            return advance(stepper, y, t, cmd, lp.kp, prof)

        try:
            fast = period_loop_for(self, lp, stepper, rec, prof, n_ctrl) if self.period_loop else None
            if fast is None:
                for j in range(n_ctrl + 1):
                    y = instant(j, y)
                    if y is None:
                        break
                    if bar is not None and j % 91 == 0:
                        bar.update(91)
            else:
                while True:
                    j_end = min(j + CHUNK, n_ctrl + 1, n_ctrl + 1 if lp.sched_j is None else lp.sched_j)
                    if j < j_end:
                        j0 = j
                        j, stop = fast.run(j, j_end)
                        y = stepper.blk.y
                        if stop != PN_PERIOD_DONE and stop != PN_PERIOD_AT_CHECK:
                            self._compiled_fault(fast, stop, j * Ts)
                        if bar is not None:
                            bar.update(j - j0)
                        if j > n_ctrl:
                            break
                        if stop == PN_PERIOD_DONE and (lp.sched_j is None or lp.sched_j > j):
                            continue
                    # sample j in Python: a timed event is due, or one of its checks ends the run
                    y = instant(j, y)
                    if y is None:
                        break
                    j += 1
        except _Fault as f:
            status, message, fault_t = "fault", f.message, f.t
        except KeyboardInterrupt:
            status, message, fault_t = "interrupted", "interrupted by the user", j * Ts
        finally:
            rec.finish(radii=not radii_later)  # the radii of the last rows (a fault or an interrupt included)
            wall = time.perf_counter() - wall0
            if bar is not None:
                bar.close()
            me_stats = plant.me_stats if hasattr(plant, "me_stats") else {}
            log = getattr(plant, "log", None)
            fmu_log = list(log.lines) if log is not None else None
            self._release(plant, failed=status != "ok")
        prof = prof or Profile(plant_s=0.0, controller_s=0.0)
        prof["total_s"] = wall
        prof["other_s"] = wall - prof["plant_s"] - prof["controller_s"]
        from .plant_mapping import constant_output_warnings

        warnings = sc.nyquist_warnings() + self.input_warnings
        warnings += constant_output_warnings(rec.recorder, sc.plant.mapping, self.valve_input, self.i_pa, self.i_pb)
        plant_info = self.plant_info.copy()
        if me_stats:
            plant_info["me_stats"] = me_stats
        return RunResult(sc, rec.recorder, status, message, fault_t, wall, min(j, n_ctrl) * Ts,
                         prof if profile else Profile(), dict(self.controller.status), self.design,
                         warnings, Offline(), plant_info, list(self.schedule.applied), fmu_log)

    @staticmethod
    def _compiled_fault(fast: PeriodLoop, stop: int, t: float):
        """The fault of a sample the compiled loop ended, raised as :meth:`_sample` and
        :meth:`_advance` raise it."""
        if stop == PN_PERIOD_NONFINITE_U:
            raise _Fault(f"the controller output is not finite (u = {fast.u})", t)
        try:
            fast.raise_plant_error()
        except Exception as exc:  # noqa: BLE001 - as _advance: the FMU's error ends the run
            raise _Fault(f"plant step failed: {exc}", t) from None
        raise AssertionError(f"period loop stop code {stop}")  # raise_plant_error always raises

    def _loop_settings(self, n_ctrl: int) -> "_Loop":
        """Sensors, gains and limits of a run (``kp`` and ``G`` change with timed events)."""
        sc = self.sc
        sensor = sc.sensor
        enc = Encoder(sensor.counts_per_rev, sensor.encoder_mode)
        q = enc.resolution_rad
        params = self.params
        kp = sc.analog.kp or (params["kp"] if params else None)
        G = sc.analog.dp_gain or (params["dp_command_gain"] if params else None)
        if self.valve_input and (kp is None or G is None):
            raise ValueError("analog.kp and analog.dp_gain: set both for a third-party valve-input plant")
        lo, hi = self._stroke_limits()
        schedule = self.schedule
        return _Loop(
            yref=self.reference(np.arange(n_ctrl + 1) * sc.Ts), enc=enc,
            dac=DAC(sensor.dac_bits, -sensor.dac_range, sensor.dac_range),
            delay=Delay(sensor.delay) if sensor.delay else None,
            # the generator only with noise: numpy.random's import (~7 ms) is not on a noiseless run's path
            noise=sc.noise_counts * q * np.random.default_rng(sc.seed).standard_normal(n_ctrl + 1)
            if sc.noise_counts else None,
            beta_scale=1.0 if sc.plant.mapping.beta_unit == "rad" else q, kp=kp, G=G, lo=lo, hi=hi,
            p_min=sc.limits.p_min, p_max=sc.limits.p_max or (1.2 * params["p_supply"] if params else math.inf),
            limit=sc.plant.output_limit, i_dp=1 if self.valve_input else None,
            sched_j=schedule.index[0] if len(schedule) else None, mv={"kp": kp, "G": G},
            decimation=sc.outputs.decimation)

    def _start_plant(self, lp: "_Loop"):
        """Set the plant up (or reset a cached one) and bind it: ``(y(0), FineStepper)``."""
        sc = self.sc
        plant = self.plant
        try:
            if self._reuse is not None:
                cached, reset = self._reuse
                cached.reset(start_values={**reset, **self.start_values})
            else:
                plant.setup(start_time=0.0, start_values=self.start_values)
            io = plant.bind([sc.plant.mapping.input], self.out_names)
            y = np.array(io.read(), dtype=float)
            stepper = FineStepper(plant, io, self.tables, sc.rates.fine_ratio, sc.Ts / sc.rates.fine_ratio,
                                  self.valve_input, sc.analog.v_sat, native=self.native)
        except Exception as exc:  # noqa: BLE001 - any FMU failure ends the run with its message
            self._release(plant, failed=True)
            raise ValueError(f"plant set-up failed: {exc}") from None
        return y, stepper.start(lp.kp)

    def _sample(self, lp: "_Loop", j: int, t: float, y: list, v: float, rec: RunRecorder, prof) -> float:
        """Controller instant ``j``: encoder, due events, controller, delay, D/A; records the row
        (every ``outputs.decimation``-th instant) and checks the limits (``y``: the plant outputs
        at ``t``, a list of floats). Returns the command held over the period: ``dp_d`` for a
        valve-input plant, else the D/A voltage."""
        beta = y[0] * lp.beta_scale
        if not math.isfinite(beta):
            raise _Fault(f"plant output '{self.sc.plant.mapping.beta}' is not finite", t)
        counts = lp.enc.counts(beta + lp.noise[j] if lp.noise is not None else beta)
        if lp.sched_j is not None and lp.sched_j <= j:
            self._apply_events(lp, j, t)
        y_ref = lp.yref[j]
        if prof is not None:
            c0 = time.perf_counter()
        u = self.controller.step(t, counts, y_ref)
        if not math.isfinite(u):
            raise _Fault(f"the controller output is not finite (u = {u})", t)
        if prof is not None:
            prof["controller_s"] += time.perf_counter() - c0
        u_out = lp.delay.step(u) if lp.delay else u
        u_dac = lp.dac.quantize(u_out)
        valve_input = self.valve_input
        dp_d = lp.G * u_dac if valve_input and lp.G is not None else 0.0  # valve input: G set
        i_pa, i_pb = self.i_pa, self.i_pb
        if j % lp.decimation == 0:
            pa = y[i_pa] if i_pa is not None else math.nan
            pb = y[i_pb] if i_pb is not None else math.nan
            dp = y[lp.i_dp] if lp.i_dp is not None else pa - pb
            rec.record(t, y_ref, counts, beta, u, u_dac, dp_d, dp, pa, pb, v, lp.n_events)
        self._check_limits(t, counts, lp.lo, lp.hi, y, i_pa, i_pb, lp.p_min, lp.p_max)
        limit = lp.limit
        for x in y:
            if not (abs(x) <= limit):   # NaN included; the message names the largest output
                k = int(np.argmax(np.abs(y)))
                raise _Fault(f"plant output '{self.out_names[k]}' = {y[k]:.4g} exceeds plant.output_limit = "
                             f"{limit:.4g} (the plant diverges; raise the limit if such values are physical)", t)
        return dp_d if valve_input else u_dac

    def _apply_events(self, lp: "_Loop", j: int, t: float) -> None:
        """The timed events due at instant ``j`` (they may change the analog gains)."""
        schedule = self.schedule
        for ev in schedule.due(j):
            try:
                schedule.apply(ev, t, self.plant, self.controller, lp.mv, lp.yref, j)
            except Exception as exc:  # noqa: BLE001 - a value the plant refuses ends the run, results kept
                raise _Fault(f"event at t = {ev.time:g} s refused: {exc}", t) from None
            lp.n_events += 1
        lp.kp, lp.G = lp.mv["kp"], lp.mv["G"]
        lp.sched_j = schedule.index[schedule._next] if schedule._next < len(schedule) else None

    @staticmethod
    def _advance(stepper: FineStepper, y, t: float, cmd: float, kp, prof):
        """The plant over one controller period from ``t``; an FMU error is a fault at ``t``."""
        if prof is not None:
            c0 = time.perf_counter()
        try:
            y = stepper.advance(y, t, cmd, kp)
        except Exception as exc:  # noqa: BLE001 - FMU error status: end the run, keep results
            raise _Fault(f"plant step failed: {exc}", t) from None
        if prof is not None:
            prof["plant_s"] += time.perf_counter() - c0
        return y

    def _release(self, plant, failed: bool) -> None:
        """Close the plant, unless a plant cache keeps it for the next run (dropped after a failure)."""
        cache = self.plant_cache
        if cache is not None and any(p is plant for p, _ in cache.values()):
            if not failed:
                return
            for k in [k for k, (p, _) in cache.items() if p is plant]:
                del cache[k]
        try:
            plant.close()
        except Exception:  # noqa: BLE001 - closing a broken FMU must not hide the run's result
            pass

    def _stroke_limits(self):
        sc = self.sc
        if sc.plant.stroke_counts is not None:
            return sc.plant.stroke_counts
        if self.params is not None:
            return _stroke_range_counts(self.params)
        return (-math.inf, math.inf)

    @staticmethod
    def _check_limits(t, counts, lo, hi, y, i_pa, i_pb, p_min, p_max):
        if not (lo <= counts <= hi):
            raise _Fault(f"unstable: beta = {counts} counts left the stroke [{lo:.0f}, {hi:.0f}] counts", t)
        for i, name in ((i_pa, "p_a"), (i_pb, "p_b")):
            if i is not None:
                p = y[i]
                if not (p_min <= p <= p_max):
                    raise _Fault(f"{name} = {p:.4g} Pa is outside the physical limits [{p_min:.3g}, {p_max:.3g}] Pa", t)


#: parameters -> stroke limits [counts]: the two CasADi rootfinders of stroke_range_counts cost
#: ~6 ms, once per parameter set in a process (a sweep's cases, repeated runs) rather than per run
_STROKE_CACHE: dict = {}


def _stroke_range_counts(params) -> tuple[float, float]:
    """:func:`models.trim.stroke_range_counts` of ``params`` (counts), kept per parameter set."""
    from models.trim import stroke_range_counts

    try:
        key = (tuple(params.vector()), params.options)
        hash(key)
    except TypeError:   # options that cannot be a key: computed every time
        return stroke_range_counts(params)
    if key not in _STROKE_CACHE:
        if len(_STROKE_CACHE) >= 256:
            _STROKE_CACHE.clear()
        _STROKE_CACHE[key] = stroke_range_counts(params)
    return _STROKE_CACHE[key]


class _Fault(Exception):
    def __init__(self, message: str, t: float):
        super().__init__(message)
        self.message = message
        self.t = t
