"""What a controller FMU holds, as plain numbers: :class:`ControllerFmuSpec`.

:mod:`cosim.controller_fmu` makes one from a scenario (the layering keeps scenario parsing in
``cosim``); :mod:`fmu.controller_build` compiles it. The value references and their meaning are
those of ``fmu/c/controller/controller_model.h``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

#: reference component kinds, numbered as controller_model.c's ``reference`` switch
REFERENCE_KINDS = {"sine": 0, "square": 1, "step": 2, "ramp": 3}
#: event keys the controller FMU carries out, numbered as controller_model.h's CTRL_EV_*
EVENT_KEYS = {"kp": 0, "dp_gain": 1, "reference.nominal": 2, "controller.forgetting": 3,
              "controller.estimation": 4, "controller.poles": 5}
#: controller kinds the FMU can hold
KINDS = ("lead", "adaptive")
#: largest sensor delay [samples] (controller_model.h CTRL_MAXDELAY)
MAX_DELAY = 5
#: most values of a sensor-noise table (1e6 instants: 3 hours at 91 Hz, some 25 MB of C source)
MAX_NOISE = 1_000_000
#: the least positive double: the lower bound of the settings that must be > 0
_POS = 5e-324


@dataclass(frozen=True)
class RefComponent:
    """One component of ``y_d(t)`` [counts] (cosim.scenario's Sine, Square, Step, Ramp).

    ``amplitude`` is the ramp's slope [counts/s]; ``start`` the step's time [s]; ``stop`` only
    for the ramp [s]."""

    kind: str
    amplitude: float
    frequency: float = 0.0
    phase: float = 0.0
    start: float = 0.0
    stop: float = math.inf


@dataclass(frozen=True)
class ControllerFmuSpec:
    """The controller FMU of one scenario, in SI units and encoder counts.

    Attributes
    ----------
    name : str
        Scenario name (in the model description).
    kind : str
        Controller kind, one of :data:`KINDS`.
    control_rate : float
        Controller sampling rate [Hz].
    fine_ratio : int
        Communication steps per controller period.
    counts_per_rev, encoder_round : int, bool
        Encoder resolution [counts/rev] and rounding (else truncation, the paper's counter).
    dac_bits, dac_range : int, float
        D/A converter resolution [bits] and range +/- ``dac_range`` [V].
    delay : int
        Computation delay [controller samples], 0..:data:`MAX_DELAY`.
    kp, dp_gain, v_sat : float
        Analog pressure loop (eq. 8): gain [V/Pa], pressure command per D/A volt [Pa/V], valve
        voltage limit [V].
    u_limit, switch_time : float
        Controller output limit [V]; time the adaptive design takes over [s].
    lead : (K, z0, p0)
        Lead compensator ``K (z - z0) / (z - p0)`` [V/count, 1, 1].
    nominal : float
        Reference nominal [counts].
    reference : tuple of RefComponent
        Reference components, added to ``nominal`` in order.
    events : tuple of (j, key, value)
        Controller events in the order the master applies them: instant index ``j``, a key of
        :data:`EVENT_KEYS` and the value; for ``"controller.poles"`` the value is the row of
        ``event_a_star`` that becomes the desired polynomial.
    beta_start : float
        Start value of the input ``beta`` [rad].
    order, forgetting, P0, dead_zone, cov_max : int, float
        The adaptive controller's model order n (eq. 13) and RLS settings (eq. 16-17; ``cov_max``
        0: no bound), ignored by the lead.
    a_star : tuple of float
        Desired closed-loop polynomial ``[1, a*1, .., a*_{2n-1}]`` (eq. 19), the adaptive one's.
    cond_max : float
        Condition bound of the Sylvester matrix (eq. 20) above which the last design is kept.
    event_a_star : tuple of tuple of float
        The desired polynomials the ``controller.poles.*`` events switch to, computed when the FMU
        is built (for its ``control_rate``).
    estimator : str
        ``"rls"`` (the paper's, eq. 16-17) or ``"pem"`` (controller/c/pem.c; ``pem_settings``).
    pem_settings : tuple of float
        ``(P0, tau0, J0, tau_lo, tau_hi, grid, f_c, warmup, min_samples)`` of controller/c/pem.h's
        PemSettings [1, s, V s^2/count, s, s, points, Hz, samples, samples] (controller.pem.settings).
    pem_damping : tuple of float
        The damping grid [1/s] (``(0.0,)``: section 5's model without damping).
    noise : tuple of float
        Sensor noise [rad] added to ``beta`` at instant j before the encoder, one value per
        instant of the scenario (the master's seeded draw); empty: none. The FMU refuses to sample
        past its end.
    duration : float
        The scenario's duration [s] (the default experiment's stop time).
    """

    name: str
    kind: str
    control_rate: float
    fine_ratio: int
    counts_per_rev: int
    encoder_round: bool
    dac_bits: int
    dac_range: float
    delay: int
    kp: float
    dp_gain: float
    v_sat: float
    u_limit: float
    switch_time: float
    lead: tuple
    nominal: float
    reference: tuple = ()
    events: tuple = ()
    beta_start: float = 0.0
    duration: float = 10.0
    order: int = 2
    forgetting: float = 0.98
    P0: float = 1e4
    dead_zone: float = 0.0
    cov_max: float = 0.0
    a_star: tuple = ()
    cond_max: float = 1e8
    event_a_star: tuple = ()
    estimator: str = "rls"
    pem_settings: tuple = ()
    pem_damping: tuple = ()
    noise: tuple = ()

    def check(self) -> "ControllerFmuSpec":
        """Refuse what the FMU cannot hold, naming the setting."""
        if self.kind not in KINDS:
            raise ValueError(f"controller.kind = {self.kind!r}: the controller FMU holds {', '.join(KINDS)} "
                             "controllers so far")
        if not (0 <= self.delay <= MAX_DELAY):
            raise ValueError(f"sensor.delay = {self.delay}: the controller FMU takes 0..{MAX_DELAY} samples")
        if self.kind == "adaptive" and len(self.a_star) != 2 * self.order:
            raise ValueError(f"a_star has {len(self.a_star)} coefficients; the order {self.order} needs {2 * self.order}")
        for c in self.reference:
            if c.kind not in REFERENCE_KINDS:
                raise ValueError(f"reference component kind {c.kind!r}: use one of {', '.join(REFERENCE_KINDS)}")
        for j, key, val in self.events:
            if key not in EVENT_KEYS or j < 0:
                raise ValueError(f"controller FMU event {key!r} at instant {j}: keys are {', '.join(EVENT_KEYS)}")
            if key == "controller.poles" and not (0 <= val < len(self.event_a_star)):
                raise ValueError(f"controller FMU event at instant {j}: no desired polynomial number {val}")
        if len(self.noise) > MAX_NOISE:
            raise ValueError(f"noise_counts: the controller FMU holds the noise of at most {MAX_NOISE} controller "
                             f"instants, this run has {len(self.noise)}; shorten it or set noise_counts = 0")
        if self.estimator not in ("rls", "pem"):
            raise ValueError(f"estimator {self.estimator!r}: the controller FMU has 'rls' and 'pem'")
        if self.estimator == "pem" and (self.order != 3 or len(self.pem_settings) != 9 or not self.pem_damping):
            raise ValueError("the prediction-error estimator needs order 3, its 9 settings and a damping grid")
        if self.estimator == "pem" and any(k == "controller.forgetting" for _, k, _ in self.events):
            raise ValueError("events: controller.forgetting does not reach the prediction-error estimator "
                             "(its memory is fixed at its start); remove the event")
        if any(len(a) != 2 * self.order for a in self.event_a_star):
            raise ValueError(f"event_a_star: each polynomial needs {2 * self.order} coefficients")
        return self

    @property
    def fine_step(self) -> float:
        """The communication step [s], ``1 / (control_rate x fine_ratio)`` as the FMU computes it."""
        return 1.0 / self.control_rate / float(self.fine_ratio)

    def parameters(self) -> list[tuple]:
        """``(name, unit, description, value, min, max, fixed)`` in value-reference order (1000 + i),
        the order of controller_model.h's CTRL_P_*."""
        K, z0, p0 = self.lead
        big = math.inf
        rows = [
            ("kp", "V/Pa", "analog pressure-loop gain (eq. 8)", self.kp, _POS, big, False),
            ("dp_gain", "Pa/V", "pressure-difference command per D/A volt, dp_d = dp_gain u_dac", self.dp_gain,
             -big, big, False),
            ("v_sat", "V", "valve voltage limit of the analog loop", self.v_sat, _POS, big, True),
            ("u_limit", "V", "limit of the controller output", self.u_limit, _POS, big, True),
            ("switch_time", "s", "time the adaptive design takes over from the lead", self.switch_time, 0.0, big,
             True),
            ("lead_K", "V", "lead gain K [V/count] of K (z - z0) / (z - p0)", K, -big, big, True),
            ("lead_z0", "1", "lead zero z0", z0, -big, big, True),
            ("lead_p0", "1", "lead pole p0, in (-1, 1)", p0, -1.0, 1.0, True),
            ("reference_nominal", "1", "nominal of the reference y_d [counts]", self.nominal, -big, big, True),
            ("control_rate", "Hz", "controller sampling rate (the communication step is 1/(control_rate x "
             f"{self.fine_ratio}))", self.control_rate, _POS, big, True),
            ("dac_range", "V", f"the {self.dac_bits}-bit D/A converter spans +/- dac_range", self.dac_range, _POS, big,
             True),
        ]
        if self.kind == "adaptive" and self.estimator == "pem":
            rows += [("forgetting", "1", "forgetting factor lambda of the prediction-error estimator (eq. 15)",
                      self.forgetting, _POS, 1.0, True)]
        elif self.kind == "adaptive":
            rows += [
                ("forgetting", "1", "RLS forgetting factor lambda (eq. 16-17)", self.forgetting, _POS, 1.0, False),
                ("P0", "1", "initial RLS covariance P(0) = P0 I", self.P0, _POS, big, True),
                ("dead_zone", "1", "RLS dead zone [counts]", self.dead_zone, 0.0, big, True),
                ("cov_max", "1", "bound on trace(P); 0: none", self.cov_max, 0.0, big, True),
            ]
        return rows
