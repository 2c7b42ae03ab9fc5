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

Faults end the run with a message: an FMU call that fails or returns NaN, ``beta`` leaving the
stroke, pressures outside ``[limits.p_min, limits.p_max]``. Everything recorded up to the fault is
kept and written.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from controller import (DAC, AdaptiveConfig, AdaptivePolePlacement, Delay, Encoder, LeadCompensator, PressureLoop,
                        MRACConfig, ModelReferenceAdaptive, design_lead)

from .scenario import Scenario

#: the compiled fine loop runs at most this many plant steps per call, so that Ctrl-C (handled
#: between calls) ends a run within well under a second even with a huge ``rates.fine_ratio``
FINE_CHUNK = 2000


@dataclass
class RunResult:
    scenario: Scenario
    recorder: object
    status: str                 # "ok" or "fault"
    message: str = ""
    fault_time: float | None = None
    wall_time: float = 0.0
    sim_time: float = 0.0
    profile: dict = field(default_factory=dict)
    controller_status: dict = field(default_factory=dict)
    design: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    offline: dict = field(default_factory=dict)
    plant_info: dict = field(default_factory=dict)
    events: list = field(default_factory=list)
    fmu_log: list | None = None   # the plant FMU's newest log lines (all of them go to fmu.log)


class LeadOnly:
    """The fixed lead compensator behind the controllers' ``step(t, y, y_ref)`` interface."""

    def __init__(self, lead: LeadCompensator):
        self.lead = lead
        self.status = {}

    def setup(self):
        self.lead.reset()
        return self

    def step(self, t, y, y_ref):
        return self.lead.step(y - y_ref)


class Master:
    """Configure with a :class:`~cosim.scenario.Scenario`, then :meth:`setup`, then :meth:`run`."""

    def __init__(self, scenario: Scenario, plant=None, native: bool = True, plant_cache: dict | None = None,
                 fmu_log=None):
        """``plant``: an already opened plant object (uniform interface) to use instead of the
        scenario's ``[plant]`` (tests, embedding); its start values come from ``plant.start``.
        ``fmu_log``: a file that receives the plant FMU's log messages (kept in memory anyway)."""
        self.sc = scenario
        self.fmu_log = fmu_log
        self._given_plant = plant
        self.native = native  # compiled fine loop for CS FMUs (bit-identical to the Python loop)
        # FMU path -> [opened FmuPlant, names of parameters set by earlier runs]: a sweep worker
        # extracts and instantiates each FMU once and resets it between cases.
        self.plant_cache = plant_cache
        self._reused = False
        self._ready = False

    # ------------------------------------------------------------------ setup
    def setup(self) -> "Master":
        from models.parameters import ParameterSet

        sc = self.sc
        spec = sc.plant
        self.design = {}
        if spec.kind in ("builtin", "casadi"):
            self.params = ParameterSet.paper().with_overrides(spec.parameters, **spec.options)
        else:
            self.params = None
        self.plant, self.start_values = self._open_plant()
        try:
            self._setup_rest()
        except BaseException:
            if self._given_plant is None:
                self._release(self.plant, failed=True)  # no extracted FMU left behind
            raise
        self._ready = True
        return self

    def _setup_rest(self) -> None:
        sc = self.sc
        spec = sc.plant
        self.plant_info = self._plant_info()
        self.tables = self._further_inputs()
        m = spec.mapping
        self.valve_input = m.input_kind == "valve"
        self._check_mapping()
        outs = [m.beta]
        if self.valve_input:
            outs.append(m.dp)
        self.i_pa = self.i_pb = None
        for key in ("p_a", "p_b"):
            name = getattr(m, key)
            if name and (name in self._available_outputs() or key in m.model_fields_set):
                outs.append(name)  # explicit names were checked by _check_mapping
        if m.p_a in outs:
            self.i_pa = outs.index(m.p_a)
        if m.p_b in outs:
            self.i_pb = outs.index(m.p_b)
        self.out_names = outs
        self.controller = self._make_controller()
        from .events import EventSchedule

        self.schedule = EventSchedule(sc)
        self.schedule.check(self.plant, self.controller, self.params)

    def _plant_info(self) -> dict:
        """What actually runs: FMI version, interface and model identifier (summary.json)."""
        pl = self.plant
        if hasattr(pl, "model_identifier"):
            return {"kind": self.sc.plant.kind, "fmi_version": pl.md.fmiVersion, "interface": pl.kind,
                    "model_identifier": pl.model_identifier, "model_name": pl.md.modelName, "path": str(pl.path)}
        return {"kind": self.sc.plant.kind, "interface": type(pl).__name__}

    def _further_inputs(self) -> list:
        """Check ``plant.inputs``; held values join the start values, time tables are returned as
        ``[(input name, TimeTable)]`` to be set at every fine step."""
        spec = self.sc.plant
        if not spec.inputs:
            return []
        from .scenario import InputTable
        from .timetable import TimeTable

        info = self.plant.info["inputs"] if hasattr(self.plant, "info") else {}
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
                self.start_values[name] = val
        return tables

    def _variable_error(self, name: str) -> str | None:
        """Why ``name`` is no variable of the plant (None: it is one)."""
        pl = self.plant
        if hasattr(pl, "vars"):
            # the variable's name only: array elements are resolved at bind time, when FMI 3
            # structural parameters (set with the start values) have given the shapes
            base = name.split("[", 1)[0].strip()
            return None if base in pl.vars.by_name else "the plant has no variable of that name"
        return None if name in self._available_outputs() else "no such output"

    def _has_variable(self, name: str) -> bool:
        return self._variable_error(name) is None

    def _check_mapping(self) -> None:
        """Every name in ``plant.mapping`` must exist in the plant: a typo is an error, never a
        silently missing signal (a missing p_a/p_b would switch the pressure limits off). Only
        p_a/p_b left at their defaults may be absent (a plant without chamber pressures)."""
        m = self.sc.plant.mapping
        outs = self._available_outputs()
        hint = f"(the plant's outputs: {', '.join(outs[:20]) or 'none'}{' ...' if len(outs) > 20 else ''})"
        if self.valve_input and not m.dp:
            raise ValueError("plant.mapping.dp: the analog pressure loop needs the pressure-difference output "
                             "(or set plant.mapping.input_kind = \"command\")")
        pl = self.plant
        if hasattr(pl, "vars"):
            ins = list(pl.info["inputs"])
            if m.input not in ins:
                raise ValueError(f"plant.mapping.input = '{m.input}': the FMU has no input of that name "
                                 f"(its inputs: {', '.join(ins) or 'none'})")
        for key in ("beta", "dp", "p_a", "p_b"):
            name = getattr(m, key)
            if not name or (key == "dp" and not self.valve_input):
                continue
            if key in ("p_a", "p_b") and key not in m.model_fields_set:
                continue
            why = self._variable_error(name)
            if why is not None:
                raise ValueError(f"plant.mapping.{key} = '{name}': {why} {hint}; "
                                 "fix the spelling" + (f", or leave plant.mapping.{key} out if the plant has no "
                                                       "such output" if key in ("p_a", "p_b") else ""))

    def _available_outputs(self) -> list[str]:
        pl = self.plant
        if hasattr(pl, "info"):
            return list(pl.info["outputs"])
        return list(pl.output_names)

    def _open_plant(self):
        spec = self.sc.plant
        if self._given_plant is not None:
            return self._given_plant, dict(spec.start)
        if spec.kind == "casadi":
            from .plants import CasadiPlant

            return CasadiPlant(self.params), self._trim_start()
        from fmu.loader import FmuPlant

        if spec.kind == "builtin":
            from fmu.build import build_fmu
            from models.parameters import ParameterSet

            # Build with default values (cached per structure); set the overrides at run time.
            v, kind = spec.builtin_interface
            path = build_fmu(v, kind, ParameterSet.paper().with_overrides(**spec.options))
            start = {f"{k}_start": v for k, v in self._trim_start().items()}
            kind, version = kind, v
        else:
            path, start = spec.fmu, dict(spec.start)
            kind, version = spec.fmu_kind, spec.fmi_version
        key = f"{path}|{kind}|{version}"
        fmu_params = self._fmu_parameters()
        if self.plant_cache is not None and key in self.plant_cache:
            plant, touched = self.plant_cache[key]
            info = plant.info["parameters"]
            # parameters an earlier case changed go back to their start values first
            self._reset_values = {n: info[n]["start"] for n in touched if n in info}
            self._reset_values.update(fmu_params)
            touched.update(fmu_params)
            self._reused = True
            return plant, start
        plant = FmuPlant.open(path, instance_name="plant", kind=kind, fmi_version=version,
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

    def _fmu_parameters(self) -> dict:
        """``plant.parameters`` that go to the FMU: for the built-in plant only the plant's own;
        the controller settings among them (kp, dp_command_gain, control_rate) stay with the master."""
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

    def _lead(self) -> LeadCompensator:
        sc = self.sc
        ld = sc.controller.lead
        if ld.K is not None:
            return LeadCompensator(ld.K, ld.z0, ld.p0, u_limit=sc.controller.u_limit)
        J_hat, tau = ld.J_hat, ld.tau
        if J_hat is None or tau is None:
            if self.params is None:
                raise ValueError(
                    "controller.lead: for a third-party plant give K, z0, p0 or the design model "
                    "J_hat [V s^2/count] and tau [s]")
            from models.discretize import discretize
            from models.linearize import linearize

            p = self.params.with_overrides({"counts_per_rev": sc.sensor.counts_per_rev,
                                            "control_rate": sc.rates.control_hz})
            dis = discretize(linearize(sc.reference.nominal, p), sc.Ts)
            J_hat = J_hat or dis.reduced.J_hat
            tau = tau or dis.reduced.tau
            self.design["reduced_arma"] = {"a": dis.reduced.arma()[0].tolist(), "b": dis.reduced.arma()[1].tolist()}
        lead = design_lead(J_hat, tau, sc.Ts, crossover_hz=ld.crossover_hz,
                           phase_margin_deg=ld.phase_margin_deg, u_limit=sc.controller.u_limit)
        self.design.update({"J_hat": J_hat, "tau": tau, "lead": {"K": lead.K, "z0": lead.z0, "p0": lead.p0}})
        return lead

    def _make_controller(self):
        c = self.sc.controller
        lead = self._lead()
        if c.kind == "lead":
            return LeadOnly(lead).setup()
        if c.kind == "adaptive":
            cfg = AdaptiveConfig(n=c.order, forgetting=c.forgetting, P0=c.P0, dead_zone=c.dead_zone,
                                 cov_max=c.cov_max, switch_time=c.switch_time, Ts=self.sc.Ts,
                                 wn=c.poles.wn, zeta=c.poles.zeta, fast_pole=c.poles.fast,
                                 u_limit=c.u_limit, lead=lead, estimator=c.estimator)
            return AdaptivePolePlacement(cfg).setup()
        cfg = MRACConfig(n=c.order, forgetting=c.forgetting, P0=c.P0, dead_zone=c.dead_zone,
                         switch_time=c.switch_time, Ts=self.sc.Ts, wn=c.mrac_wn, zeta=c.mrac_zeta,
                         u_limit=c.u_limit, lead=lead, zero_radius=c.zero_radius, zeta_min=c.mrac_zeta_min,
                         observer_pole=c.mrac_observer_pole)
        return ModelReferenceAdaptive(cfg).setup()

    # ------------------------------------------------------------------ helpers
    def reference(self, t: np.ndarray) -> np.ndarray:
        """``y_d(t)`` in counts at the controller instants ``t``."""
        ref = self.sc.reference
        y = np.full_like(t, ref.nominal, dtype=float)
        for c in ref.components:
            on = t >= c.start if hasattr(c, "start") and c.kind != "ramp" else None
            if c.kind == "sine":
                y += np.where(on, c.amplitude * np.sin(2 * np.pi * c.frequency * (t - c.start) + c.phase), 0.0)
            elif c.kind == "square":
                y += np.where(on, c.amplitude * np.sign(np.sin(2 * np.pi * c.frequency * (t - c.start)) + 1e-300), 0.0)
            elif c.kind == "step":
                y += np.where(t >= c.time, c.amplitude, 0.0)
            elif c.kind == "ramp":
                y += c.slope * (np.clip(t, c.start, c.stop) - c.start)
        return y

    def _columns(self):
        c = self.sc.controller
        n = c.order if c.kind != "lead" else 0
        cols = [("t_s", "s", "time"), ("ref_counts", "counts", "desired position y_d"),
                ("beta_counts", "counts", "encoder reading (truncated)"), ("beta_rad", "rad", "arm angle"),
                ("u_ctrl_V", "V", "controller output before the D/A"), ("u_dac_V", "V", "D/A output held (ZOH)"),
                ("dp_cmd_Pa", "Pa", "pressure-difference command dp_d"), ("dp_Pa", "Pa", "pressure difference"),
                ("p_a_Pa", "Pa", "pressure in chamber A"), ("p_b_Pa", "Pa", "pressure in chamber B"),
                ("v_valve_V", "V", "valve voltage from the analog loop (last fine step)")]
        cols += [(f"theta_a{i+1}", "1", f"estimate a{i+1}") for i in range(n)]
        cols += [(f"theta_b{i+1}", "counts/V", f"estimate b{i+1}") for i in range(n)]
        cols += [(f"l{i}", "1", f"compensator L coefficient {i}") for i in range(max(n, 2))]
        cols += [(f"p{i}", "V/count", f"compensator P coefficient {i}") for i in range(max(n, 2))]
        cols += [("P_trace", "1", "trace of the RLS covariance"), ("adapting", "1", "1 after the switch time"),
                 ("events", "1", "timed events applied so far")]
        return cols, n

    # ------------------------------------------------------------------ run
    def run(self, progress: bool = False, profile: bool = False) -> RunResult:
        """Run the scenario; faults end it with everything recorded so far kept."""
        # A diverging third-party plant is ended by plant.output_limit; overflow on the way there
        # must not print numpy warnings over the progress bar.
        with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
            return self._run(progress, profile)

    def _run(self, progress: bool, profile: bool) -> RunResult:
        if not self._ready:
            self.setup()
        from .recorder import Recorder

        sc = self.sc
        Ts = sc.Ts
        N = sc.rates.fine_ratio
        h = Ts / N
        n_ctrl = int(round(sc.duration / Ts))
        tj = np.arange(n_ctrl + 1) * Ts
        yref = self.reference(tj)
        cols, n = self._columns()
        dec = sc.outputs.decimation
        rec = Recorder(cols, n_ctrl // dec + 2)
        ctrl = self.controller
        adaptive = n > 0
        ncoef = max(n, 2)
        # what the controller exposes for recording is resolved once, not at every sample
        coef = ctrl if hasattr(ctrl, "l") else getattr(ctrl, "lead", None)
        has_trace = hasattr(ctrl, "P_trace")

        sensor = sc.sensor
        enc = Encoder(sensor.counts_per_rev, sensor.encoder_mode)
        q = enc.resolution_rad
        dac = DAC(sensor.dac_bits, -sensor.dac_range, sensor.dac_range)
        delay = Delay(sensor.delay) if sensor.delay else None
        rng = np.random.default_rng(sc.seed)
        noise = sc.noise_counts * q * rng.standard_normal(n_ctrl + 1) if sc.noise_counts else None

        params = self.params
        kp = sc.analog.kp or (params["kp"] if params else None)
        G = sc.analog.dp_gain or (params["dp_command_gain"] if params else None)
        if self.valve_input and (kp is None or G is None):
            raise ValueError("analog.kp and analog.dp_gain: set both for a third-party valve-input plant")
        vs = sc.analog.v_sat
        beta_scale = 1.0 if sc.plant.mapping.beta_unit == "rad" else q
        lo, hi = self._stroke_limits()
        p_min = sc.limits.p_min
        p_max = sc.limits.p_max or (1.2 * params["p_supply"] if params else math.inf)

        plant = self.plant
        status, message, fault_t = "ok", "", None
        prof = {"plant_s": 0.0, "controller_s": 0.0}
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=n_ctrl, desc=sc.name, unit="T", leave=False, mininterval=0.5)
        wall0 = time.perf_counter()
        try:
            if self._reused:
                plant.reset(start_values={**self._reset_values, **self.start_values})
            else:
                plant.setup(start_time=0.0, start_values=self.start_values)
            io = plant.bind([sc.plant.mapping.input], self.out_names)
            y = np.array(io.read(), dtype=float)
            from .fine_loop import native_block

            blk = native_block(io) if self.native else None
            xio = plant.bind([n for n, _ in self.tables], []) if self.tables else None
            if xio is not None and blk is not None:
                if xio.native() is None:
                    blk = None  # a Float32 or array table input: the Python loop sets it
                else:
                    blk.bind_extra([g_vr for g in xio._in for g_vr in g.vr[:g.n_vr]])
        except Exception as exc:  # noqa: BLE001 - any FMU failure ends the run with its message
            self._release(plant, failed=True)
            raise ValueError(f"plant set-up failed: {exc}") from None
        tables = [tab for _, tab in self.tables]
        fine_t = np.arange(N) * h
        extra = None
        limit = sc.plant.output_limit
        i_dp = 1 if self.valve_input else None
        i_pa, i_pb = self.i_pa, self.i_pb
        v = 0.0
        perf = time.perf_counter
        step = io.step
        ploop = PressureLoop(kp, vs) if self.valve_input else None
        schedule = self.schedule
        sched_j = schedule.index[0] if len(schedule) else None
        mv = {"kp": kp, "G": G}
        n_events = 0
        j = 0
        try:
            for j in range(n_ctrl + 1):
                t = j * Ts
                beta = y[0] * beta_scale
                if not math.isfinite(beta):
                    raise _Fault(f"plant output '{sc.plant.mapping.beta}' is not finite", t)
                counts = enc.counts(beta + noise[j] if noise is not None else beta)
                if sched_j is not None and sched_j <= j:
                    for ev in schedule.due(j):
                        schedule.apply(ev, t, plant, ctrl, mv, yref, j)
                        n_events += 1
                    kp, G = mv["kp"], mv["G"]
                    sched_j = schedule.index[schedule._next] if schedule._next < len(schedule) else None
                if profile:
                    c0 = perf()
                u = ctrl.step(t, counts, yref[j])
                if not math.isfinite(u):
                    raise _Fault(f"the controller output is not finite (u = {u})", t)
                if profile:
                    prof["controller_s"] += perf() - c0
                u_out = delay.step(u) if delay else u
                u_dac = dac.quantize(u_out)
                dp_d = G * u_dac if self.valve_input else 0.0
                if j % dec == 0:
                    pa = y[i_pa] if i_pa is not None else math.nan
                    pb = y[i_pb] if i_pb is not None else math.nan
                    dp = y[i_dp] if i_dp is not None else pa - pb
                    row = [t, yref[j], counts, beta, u, u_dac, dp_d, dp, pa, pb, v]
                    if adaptive:
                        row += list(ctrl.theta)
                    lc = list(coef.l)[:ncoef] if coef is not None else []
                    pc = list(coef.p)[:ncoef] if coef is not None else []
                    row += lc + [math.nan] * (ncoef - len(lc)) + pc + [math.nan] * (ncoef - len(pc))
                    row += [ctrl.P_trace if has_trace else math.nan, float(ctrl.status.get("adapting", False)),
                            float(n_events)]
                    rec.add(row)
                self._check_limits(t, counts, lo, hi, y, i_pa, i_pb, p_min, p_max)
                if not (np.max(np.abs(y)) <= limit):
                    k = int(np.argmax(np.abs(y)))
                    raise _Fault(f"plant output '{self.out_names[k]}' = {y[k]:.4g} exceeds plant.output_limit = "
                                 f"{limit:.4g} (the plant diverges; raise the limit if such values are physical)", t)
                if j == n_ctrl:
                    break
                if tables:
                    extra = np.ascontiguousarray(np.hstack([tab(t + fine_t) for tab in tables]))
                if profile:
                    c0 = perf()
                try:
                    if blk is not None and N <= FINE_CHUNK:
                        y = blk.run(N, h, self.valve_input, dp_d if self.valve_input else u_dac,
                                    kp or 0.0, vs, 1, extra)
                        v = blk.last_v
                    elif blk is not None:
                        for k0 in range(0, N, FINE_CHUNK):
                            nk = min(FINE_CHUNK, N - k0)
                            y = blk.run(nk, h, self.valve_input, dp_d if self.valve_input else u_dac,
                                        kp or 0.0, vs, 1, extra[k0:k0 + nk] if extra is not None else None)
                        v = blk.last_v
                    elif self.valve_input:
                        if ploop.kp != kp:
                            ploop = PressureLoop(kp, vs)
                        for k in range(N):
                            v = ploop.voltage(dp_d, y[1])   # eq. 8
                            if extra is not None:
                                xio.set_inputs(extra[k])
                            y = step(h, (v,))
                    else:
                        v = u_dac
                        for k in range(N):
                            if extra is not None:
                                xio.set_inputs(extra[k])
                            y = step(h, (v,))
                except _Fault:
                    raise
                except Exception as exc:  # noqa: BLE001 - FMU error status: end the run, keep results
                    raise _Fault(f"plant step failed: {exc}", t) from None
                if profile:
                    prof["plant_s"] += perf() - c0
                if bar is not None and j % 91 == 0:
                    bar.update(91)
        except _Fault as f:
            status, message, fault_t = "fault", f.message, f.t
        except KeyboardInterrupt:
            status, message, fault_t = "interrupted", "interrupted by the user", j * Ts
        finally:
            wall = time.perf_counter() - wall0
            if bar is not None:
                bar.close()
            me_stats = plant.me_stats if hasattr(plant, "me_stats") else {}
            fmu_log = list(plant.log.lines) if getattr(plant, "log", None) is not None else None
            self._release(plant, failed=status != "ok")
        prof["total_s"] = wall
        prof["other_s"] = wall - prof["plant_s"] - prof["controller_s"]
        res = RunResult(sc, rec, status, message, fault_t, wall, min(j, n_ctrl) * Ts, prof if profile else {},
                        dict(getattr(ctrl, "status", {})), self.design, sc.nyquist_warnings())
        res.plant_info = dict(self.plant_info)
        res.events = list(schedule.applied)
        res.fmu_log = fmu_log
        if me_stats:
            res.plant_info["me_stats"] = me_stats
        return res

    def _release(self, plant, failed: bool) -> None:
        """Close the plant, unless a plant cache keeps it for the next run (dropped after a failure)."""
        cached = self.plant_cache is not None and any(p is plant for p, _ in self.plant_cache.values())
        if cached and not failed:
            return
        if cached:
            for k in [k for k, (p, _) in self.plant_cache.items() if p is plant]:
                del self.plant_cache[k]
        try:
            plant.close()
        except Exception:  # noqa: BLE001 - closing a broken FMU must not hide the run's result
            pass

    def _stroke_limits(self):
        sc = self.sc
        if sc.plant.stroke_counts is not None:
            return sc.plant.stroke_counts
        if self.params is not None:
            from models.trim import stroke_range_counts

            return stroke_range_counts(self.params)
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


class _Fault(Exception):
    def __init__(self, message: str, t: float):
        super().__init__(message)
        self.message = message
        self.t = t
