"""A scenario's controller as the numbers of a controller FMU (:class:`fmu.controller_spec.ControllerFmuSpec`).

The master's own set-up decides them: the lead design of :func:`cosim.controllers.make_lead`, the
analog gains (``analog.kp`` / ``analog.dp_gain``, else the built-in plant's ``kp`` /
``dp_command_gain``), the sensor settings, the reference and the controller's share of the events:
``reference.nominal``, ``controller.*`` and, for the built-in plant, ``plant.parameters.kp`` /
``dp_command_gain`` (which the master keeps, cosim/events.py). The plant's own events stay with the
plant.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from fmu.controller_spec import ControllerFmuSpec, RefComponent

from .events import MASTER_PARAMETERS, EventSchedule
from .scenario import Scenario


def _builtin_params(sc: Scenario):
    from models.parameters import ParameterSet

    if sc.plant.kind not in ("builtin", "casadi"):
        return None
    return ParameterSet.paper().with_overrides(sc.plant.parameters, **sc.plant.options)


def _reference(sc: Scenario) -> tuple:
    out = []
    for c in sc.reference.components:
        if c.kind == "sine":
            out.append(RefComponent("sine", c.amplitude, c.frequency, c.phase, c.start))
        elif c.kind == "square":
            out.append(RefComponent("square", c.amplitude, c.frequency, 0.0, c.start))
        elif c.kind == "step":
            out.append(RefComponent("step", c.amplitude, 0.0, 0.0, c.time))
        else:
            out.append(RefComponent("ramp", c.slope, 0.0, 0.0, c.start, c.stop))
    return tuple(out)


def _events(sc: Scenario) -> tuple[tuple, tuple]:
    """``(j, key, value)`` of the controller's events in the order the master applies them, and
    the desired polynomials its ``controller.poles.*`` events switch to (controller.adaptive's
    set_design: the pair in use with the one value changed)."""
    sched = EventSchedule(sc)
    out, polys = [], []
    c = sc.controller
    wn, zeta = c.poles.wn, c.poles.zeta
    for j, ev in zip(sched.index, sched.events):
        for key, val in ev.set.items():
            if key == "reference.nominal":
                out.append((j, key, float(val)))
            elif key.startswith("plant.parameters.") and sc.plant.kind == "builtin" \
                    and key[len("plant.parameters."):] in MASTER_PARAMETERS:
                name = key[len("plant.parameters."):]
                out.append((j, "kp" if name == "kp" else "dp_gain", float(val)))
            elif key in ("controller.forgetting", "controller.estimation"):
                out.append((j, key, float(val)))
            elif key in ("controller.poles.wn", "controller.poles.zeta"):
                from controller.diophantine import desired_polynomial

                if key.endswith("wn"):
                    wn = float(val)
                else:
                    zeta = float(val)
                polys.append(tuple(float(x) for x in desired_polynomial(c.order, sc.Ts, wn, zeta, c.poles.fast)))
                out.append((j, "controller.poles", float(len(polys) - 1)))
    return tuple(out), tuple(polys)


def _noise(sc: Scenario) -> tuple:
    """The sensor noise [rad] of every instant of the run, drawn as the master draws it."""
    if not sc.noise_counts:
        return ()
    import numpy as np

    from controller import Encoder

    n_ctrl = int(round(sc.duration / sc.Ts))
    q = Encoder(sc.sensor.counts_per_rev, sc.sensor.encoder_mode).resolution_rad
    rng = np.random.default_rng(sc.seed)
    return tuple((sc.noise_counts * q * rng.standard_normal(n_ctrl + 1)).tolist())


def _estimator(sc: Scenario) -> dict:
    """The estimator's fields of the spec: the settings controller.estimators.make_estimator gives it."""
    c = sc.controller
    if c.estimator == "rls":
        return {"estimator": "rls"}
    from controller.estimators import ROBUST
    from controller.pem import settings

    name = ROBUST if c.estimator == "robust" else c.estimator
    if name not in ("pem", "pem-damped"):
        raise ValueError(f"controller.estimator = {c.estimator!r}: the controller FMU has no such estimator")
    try:
        cfg = settings(c.order, sc.Ts, c.forgetting, damping=name == "pem-damped")
    except ValueError as exc:
        raise ValueError(f"controller.estimator = {c.estimator!r}: {exc}") from None
    return {"estimator": "pem", "pem_damping": tuple(cfg.damping_grid),
            "pem_settings": (cfg.P0, cfg.tau0, cfg.J0, cfg.tau_bounds[0], cfg.tau_bounds[1], len(cfg.xs), cfg.f_c,
                             cfg.warmup, cfg.min_samples)}


def controller_spec(sc: Scenario) -> ControllerFmuSpec:
    """The controller FMU of ``sc``: the same numbers :class:`cosim.master.Master` uses.

    Raises
    ------
    ValueError
        For what the FMU cannot hold (MRAC, some estimators), naming the setting.
    """
    from .controllers import make_lead

    c = sc.controller
    if c.kind not in ("lead", "adaptive"):
        raise ValueError(f"controller.kind = {c.kind!r}: the controller FMU holds the lead and the adaptive "
                         "pole-placement controllers ('lead', 'adaptive'), not MRAC yet")
    if c.kind == "adaptive" and c.estimator not in ("rls", "pem", "pem-damped", "robust"):
        raise ValueError(f"controller.estimator = {c.estimator!r}: the controller FMU has the paper's RLS and "
                         "the prediction-error estimators ('rls', 'pem', 'pem-damped', 'robust')")
    params = _builtin_params(sc)
    kp = sc.analog.kp or (params["kp"] if params else None)
    G = sc.analog.dp_gain or (params["dp_command_gain"] if params else None)
    if kp is None or G is None:
        raise ValueError("analog.kp and analog.dp_gain: set both for a third-party plant")
    lead = make_lead(sc, params, {})
    events, polys = _events(sc)
    q = 2.0 * math.pi / sc.sensor.counts_per_rev
    adaptive: dict[str, Any] = {}
    if c.kind == "adaptive":
        from controller.diophantine import DEFAULT_COND_MAX, desired_polynomial

        adaptive = dict(order=c.order, forgetting=c.forgetting, P0=c.P0, dead_zone=c.dead_zone,
                        cov_max=c.cov_max or 0.0, cond_max=DEFAULT_COND_MAX,
                        a_star=tuple(float(x) for x in desired_polynomial(c.order, sc.Ts, c.poles.wn, c.poles.zeta,
                                                                          c.poles.fast)))
        adaptive.update(_estimator(sc))
    return ControllerFmuSpec(
        name=sc.name, kind=c.kind, control_rate=sc.rates.control_hz, fine_ratio=sc.rates.fine_ratio,
        counts_per_rev=sc.sensor.counts_per_rev, encoder_round=sc.sensor.encoder_mode == "round",
        dac_bits=sc.sensor.dac_bits, dac_range=sc.sensor.dac_range, delay=sc.sensor.delay,
        kp=float(kp), dp_gain=float(G), v_sat=sc.analog.v_sat, u_limit=c.u_limit, switch_time=c.switch_time,
        lead=(lead.K, lead.z0, lead.p0), nominal=sc.reference.nominal, reference=_reference(sc),
        events=events, event_a_star=polys, noise=_noise(sc), beta_start=sc.reference.nominal * q,
        duration=sc.duration, **adaptive).check()


def core_dir() -> Path:
    """The folder of the controller's compiled core, which the FMU compiles too."""
    import controller

    return Path(controller.__file__).resolve().parent / "c"


def build_controller(sc: Scenario, fmi_version: int = 2, out=None) -> Path:
    """Build the controller FMU of ``sc`` (:func:`fmu.controller_build.build_controller_fmu`)."""
    from fmu.controller_build import build_controller_fmu

    return build_controller_fmu(controller_spec(sc), core_dir(), fmi_version, out=out)


def controller_token(sc: Scenario, fmi_version: int = 2) -> str:
    """The instantiation token the controller FMU of ``sc`` has (no build needed)."""
    from fmu.controller_build import controller_token as token

    return token(controller_spec(sc), core_dir(), fmi_version)
