"""The digital controller a scenario asks for, built from its ``[controller]`` table."""
from __future__ import annotations

from typing import Any

from controller.lead import LeadCompensator, design_lead
from models.parameters import ParameterSet

from .protocols import Controller
from .result import Design
from .scenario import Scenario


class LeadOnly:
    """The fixed lead compensator behind the controllers' ``step(t, y, y_ref)`` interface."""

    def __init__(self, lead: LeadCompensator):
        self.lead = lead
        self.status: dict[str, Any] = {}

    def setup(self) -> "LeadOnly":
        self.lead.reset()
        return self

    def step(self, t: float, y: float, y_ref: float) -> float:
        return self.lead.step(y - y_ref)


def make_lead(sc: Scenario, params: ParameterSet | None, design: Design) -> LeadCompensator:
    """The scenario's lead compensator: given (K, z0, p0) or designed from (J_hat, tau), these
    from the linearised built-in plant when not given; the design goes into ``design``."""
    ld = sc.controller.lead
    if ld.K is not None and ld.z0 is not None and ld.p0 is not None:  # all or none (scenario.Lead)
        return LeadCompensator(ld.K, ld.z0, ld.p0, u_limit=sc.controller.u_limit)
    J_hat, tau = ld.J_hat, ld.tau
    if J_hat is None or tau is None:
        if params is None:
            raise ValueError(
                "controller.lead: for a third-party plant give K, z0, p0 or the design model "
                "J_hat [V s^2/count] and tau [s]")
        from controller.arma import reduced_arma
        from models.discretize import reduced_model
        from models.linearization import linearize

        p = params.with_overrides({"counts_per_rev": sc.sensor.counts_per_rev, "control_rate": sc.rates.control_hz})
        red = reduced_model(linearize(sc.reference.nominal, p), sc.Ts)
        J_hat = J_hat or red.J_hat
        tau = tau or red.tau
        # eq. 18 in closed form (equal to the ZOH of the reduced model, tests/test_discretize.py)
        a, b = reduced_arma(red.J_hat, red.tau, sc.Ts)
        design["reduced_arma"] = {"a": a.tolist(), "b": b.tolist()}
    lead = design_lead(J_hat, tau, sc.Ts, crossover_hz=ld.crossover_hz,
                       phase_margin_deg=ld.phase_margin_deg, u_limit=sc.controller.u_limit)
    design.update({"J_hat": J_hat, "tau": tau, "lead": {"K": lead.K, "z0": lead.z0, "p0": lead.p0}})
    return lead


def make_controller(sc: Scenario, params: ParameterSet | None, design: Design) -> Controller:
    """The digital controller of ``[controller]`` (lead, adaptive pole placement or MRAC), set up.
    Each kind's module is imported for that kind only (a run imports one of them)."""
    c = sc.controller
    lead = make_lead(sc, params, design)
    if c.kind == "lead":
        return LeadOnly(lead).setup()
    if c.kind == "adaptive":
        from controller.adaptive import AdaptiveConfig, AdaptivePolePlacement

        cfg = AdaptiveConfig(n=c.order, forgetting=c.forgetting, P0=c.P0, dead_zone=c.dead_zone,
                             cov_max=c.cov_max, switch_time=c.switch_time, Ts=sc.Ts,
                             wn=c.poles.wn, zeta=c.poles.zeta, fast_pole=c.poles.fast,
                             u_limit=c.u_limit, lead=lead, estimator=c.estimator)
        return AdaptivePolePlacement(cfg).setup()
    from controller.mrac import MRACConfig, ModelReferenceAdaptive

    mcfg = MRACConfig(n=c.order, forgetting=c.forgetting, P0=c.P0, dead_zone=c.dead_zone,
                      switch_time=c.switch_time, Ts=sc.Ts, wn=c.mrac_wn, zeta=c.mrac_zeta,
                      u_limit=c.u_limit, lead=lead, zero_radius=c.zero_radius, zeta_min=c.mrac_zeta_min,
                      observer_pole=c.mrac_observer_pole)
    return ModelReferenceAdaptive(mcfg).setup()
