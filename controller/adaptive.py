"""Indirect adaptive pole placement of section 6 (self-tuning regulator).

Every sample: RLS update (eq. 16-17) of the ARMA model (eq. 13-14), Diophantine solve
(eq. 19-20) and a new compensator (eq. 12). A fixed lead runs until ``switch_time`` while the
estimator already learns from the closed-loop data, as in the paper's experiments (Fig. 6-7).

The sample runs in the compiled core (``pn_adaptive_*`` of controller/c/controller_core.c), whose
context owns the RLS and Diophantine state; this class sets it up and reads its results.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.constants import TS

from .arma import check_order
from .diophantine import DEFAULT_COND_MAX, desired_polynomial
from .estimators import make_estimator
from .lead import LeadCompensator
from .rls import RLS

__all__ = ["AdaptiveConfig", "AdaptivePolePlacement"]


@dataclass
class AdaptiveConfig:
    """Settings of :class:`AdaptivePolePlacement` (units: counts, volts, seconds).

    Attributes
    ----------
    n : int
        Assumed model order (the paper used 2; 3 was "at best marginally stable").
    forgetting, P0, dead_zone, cov_max : float
        RLS settings, see :class:`~controller.rls.RLS`. ``dead_zone`` in counts.
    theta0 : sequence of float, optional
        Initial estimate ``[a1..an, b1..bn]``.
    switch_time : float
        Time [s] at which pole placement replaces the lead (5 s in Fig. 6-7).
    Ts : float
        Sampling interval [s] (1/91 s).
    wn, zeta : float
        Dominant closed-loop pair (continuous, rad/s), mapped by ``z = exp(s Ts)``.
    fast_pole : float or sequence, optional
        Remaining real z-plane poles, see :func:`~controller.diophantine.desired_polynomial`.
    u_limit : float
        Output saturation [V] (the D/A range).
    lead : LeadCompensator or (K, z0, p0), optional
        Compensator before ``switch_time``; default a mild lead ``(0.05, 0.96, 0.6)``.
    cond_max : float
        Condition-number bound of the Sylvester matrix; above it the last good compensator is
        kept (a fallback).
    estimator : str
        Parameter estimator, see :data:`controller.estimators.ESTIMATORS`: ``"rls"`` (the
        paper's eq. 16-17, the default), ``"robust"`` (the recommended quantisation-robust one),
        ``"bcls"``, ``"iv"``, ``"structured"``, ``"structured-ls"``, ``"structured-iv"``.
        Estimators that use instruments get the reference ``y_d`` as well.
    estimator_options : dict, optional
        Extra keyword arguments for the estimator's constructor (e.g. ``noise_var``).
    """

    n: int = 2
    forgetting: float = 0.98
    P0: float = 1e4
    theta0: tuple | None = None
    dead_zone: float = 0.0
    cov_max: float | None = None
    switch_time: float = 5.0
    Ts: float = TS
    wn: float = 2.0 * math.pi * 2.0
    zeta: float = 0.7
    fast_pole: object = None
    u_limit: float = 10.0
    lead: object = (0.05, 0.96, 0.6)
    cond_max: float = DEFAULT_COND_MAX
    estimator: str = "rls"
    estimator_options: dict | None = None


class AdaptivePolePlacement:
    """Adaptive pole-placement position controller (section 6).

    Use: ``ctrl = AdaptivePolePlacement(AdaptiveConfig(...)); ctrl.setup()`` then, every
    sample, ``u = ctrl.step(t, y_counts, y_ref_counts)``.

    Inputs are encoder counts, the output is the D/A voltage [V], clipped to ``u_limit``.

    Parameters
    ----------
    config : AdaptiveConfig, optional
        The settings (default ``AdaptiveConfig()``).
    estimator : object, optional
        An estimator object with the interface of :class:`~controller.rls.RLS` (``update``,
        ``theta``, ``reset``, ...) to use instead of the one ``config.estimator`` names; it runs in
        Python and hands its estimate to the compiled design every sample.

    Notes
    -----
    Safeguards (the controller never emits NaN):

    * ill-conditioned Sylvester matrix (``cond > cond_max``, near common factor of A and B):
      keep the last good compensator, ``status["n_fallbacks"] += 1``;
    * non-finite estimate: restart RLS from the last finite estimate, keep the compensator;
    * non-finite output: reset the compensator to the lead and output 0 V.
    """

    def __init__(self, config: AdaptiveConfig | None = None, estimator=None):
        self.config = config or AdaptiveConfig()
        self._estimator = estimator
        self._ready = False

    def setup(self) -> "AdaptivePolePlacement":
        """Validate the configuration and set up the compiled context (estimator, solver,
        compensator) of controller/c/controller_core.c."""
        from . import kernels

        c = self.config
        ffi, lib = kernels.load()
        n = check_order(c.n, "config.n", lib.PN_MAXN)
        if n < 2:
            raise ValueError("config.n must be >= 2 so that the dominant pair can be placed")
        if not (c.Ts > 0 and math.isfinite(c.Ts)):
            raise ValueError(f"config.Ts must be > 0 [s], got {c.Ts!r}")
        if not (c.u_limit > 0):
            raise ValueError(f"config.u_limit must be > 0 [V], got {c.u_limit!r}")
        if not (c.switch_time >= 0):
            raise ValueError(f"config.switch_time must be >= 0 [s], got {c.switch_time!r}")
        if not (float(c.cond_max) > 1.0):
            raise ValueError(f"config.cond_max must be > 1, got {c.cond_max!r}")
        self.lead = self._lead(c.lead)
        ll, pp = self.lead.l.tolist(), self.lead.p.tolist()
        history = max(n, len(ll), len(pp))
        if history > lib.PN_MAXN:
            raise ValueError(f"config.lead has {max(len(ll), len(pp))} coefficients; at most "
                             f"{lib.PN_MAXN} (the compiled core's PN_MAXN)")
        self.a_star = desired_polynomial(n, c.Ts, c.wn, c.zeta, c.fast_pole)
        ctx = ffi.new("pn_adaptive *")
        if self._estimator is not None:
            if getattr(self._estimator, "n", n) != n:
                raise ValueError(f"the estimator is of order {self._estimator.n}, config.n is {n}")
            self.rls = self._estimator
            self._external = True
        elif c.estimator == "rls":
            # the paper's RLS runs inside the context's step: the estimator object is a view of it
            self.rls = RLS(n, c.forgetting, c.P0, c.theta0, c.dead_zone, c.cov_max,
                           state=ffi.addressof(ctx, "rls"), owner=ctx)
            self._external = False
        else:
            self.rls = make_estimator(c.estimator, n, c.Ts, forgetting=c.forgetting, P0=c.P0,
                                      theta0=c.theta0, **(c.estimator_options or {}))
            self._external = True
        cfg = ffi.new("pn_adaptive_config *")
        cfg.n, cfg.history = n, history
        if self._external:  # the context's own RLS stays unused: any valid settings
            cfg.forgetting, cfg.P0 = 1.0, 1.0
        else:
            r = self.rls
            cfg.forgetting, cfg.P0, cfg.dead_zone = r.forgetting, r.P0, r.dead_zone
            cfg.cov_max = r.cov_max or 0.0
        cfg.theta0[0:2 * n] = self.rls.theta.tolist()
        cfg.a_star[0:2 * n] = self.a_star.tolist()
        cfg.cond_max, cfg.u_limit = float(c.cond_max), float(c.u_limit)
        cfg.lead_l[0:len(ll)] = ll
        cfg.lead_p[0:len(pp)] = pp
        cfg.lead_nl, cfg.lead_np = len(ll), len(pp)
        if lib.pn_adaptive_init(ctx, cfg) != 0:
            raise ValueError(f"the adaptive controller's settings are out of range: {c!r}")
        self._ffi, self._lib, self._ctx = ffi, lib, ctx
        self._step_fn, self._control_fn, self._offer_fn = lib.pn_adaptive_step, lib.pn_adaptive_control, lib.pn_adaptive_offer
        self._phi = kernels.doubles(ffi, ctx.phi, 2 * n)
        # the paper's RLS: a view of its covariance's diagonal in the context (its trace per row)
        self._P_diag = None if self._external else self.rls.P.diagonal()
        # the compensator in use, views of the context (recorded(): no cffi unpack per sample)
        self._l_view = kernels.doubles(ffi, ctx.l, lib.PN_MAXN)
        self._p_view = kernels.doubles(ffi, ctx.p, lib.PN_MAXN)
        m = getattr(self.rls, "reference_lags", 0)
        # reference samples [y_d(k-1), y_d(k-2), ..] aligned with the regressor phi(k-1)
        self._zref = [0.0] * m if m else None
        self._status = dict(adapting=False)
        self.estimating = True
        self._ready = True
        return self

    @staticmethod
    def _lead(lead) -> LeadCompensator:
        if isinstance(lead, LeadCompensator):
            return lead
        try:
            K, z0, p0 = lead
        except (TypeError, ValueError):
            raise ValueError("config.lead must be a LeadCompensator or a tuple (K, z0, p0)") from None
        return LeadCompensator(K, z0, p0)

    @property
    def status(self) -> dict:
        """Counters: ``n_updates`` (compensator redesigns), ``n_fallbacks``, ``n_nonfinite``,
        ``last_cond``, ``adapting``."""
        ctx = self._ctx
        return dict(n_updates=ctx.n_updates, n_fallbacks=ctx.n_fallbacks, n_nonfinite=ctx.n_nonfinite,
                    last_cond=ctx.last_cond, adapting=self._status["adapting"])

    def set_design(self, wn: float | None = None, zeta: float | None = None) -> None:
        """Change the dominant closed-loop pair (a timed event); the next sample solves eq. 20 for it."""
        c = self.config
        if wn is not None:
            c.wn = float(wn)
        if zeta is not None:
            c.zeta = float(zeta)
        self.a_star = desired_polynomial(c.n, c.Ts, c.wn, c.zeta, c.fast_pole)
        self._lib.pn_adaptive_set_poles(self._ctx, self.a_star.tolist())

    # ------------------------------------------------------------------ per-sample work
    def step(self, t: float, y_counts: float, y_ref_counts: float) -> float:
        """One control period (``pn_adaptive_step`` of controller/c/controller_core.c).

        The RLS update (eq. 16-17) of the ARMA model (eq. 13-14) from the second sample on while
        ``estimating``; from ``switch_time`` on, the Diophantine solve (eq. 19-20) for a new
        compensator; the compensator's output (eq. 12). Another estimator than ``"rls"`` runs in
        Python and hands its estimate to the compiled design (``pn_adaptive_offer``).

        Parameters
        ----------
        t : float
            Time [s] since start (decides lead vs. adaptive).
        y_counts : float
            Measured position y(k) [counts].
        y_ref_counts : float
            Desired position y_d(k) [counts].

        Returns
        -------
        u : float
            D/A voltage u(k) [V], finite and within ``[-u_limit, u_limit]``.
        """
        if not self._ready:
            raise ValueError("call setup() before step()")
        y = float(y_counts)
        e = y - float(y_ref_counts)
        if not math.isfinite(e):
            raise ValueError(f"y_counts and y_ref_counts must be finite, got {y_counts!r}, "
                             f"{y_ref_counts!r}")
        adapting = t >= self.config.switch_time
        self._status["adapting"] = adapting
        if not self._external:
            return self._step_fn(self._ctx, y, e, self.estimating, adapting)
        est = self.rls
        if self._ctx.k > 0 and self.estimating:
            if self._zref is None:
                th = est.update(self._phi, y)
            else:
                th = est.update(self._phi, y, self._zref)
            th = np.ascontiguousarray(th, dtype=np.float64)
            if th.size != self._phi.size:
                raise ValueError(f"the estimator returned {th.size} coefficients, the design needs 2n = "
                                 f"{self._phi.size}")
            if self._offer_fn(self._ctx, self._ffi.from_buffer("double[]", th)):
                est.reset(self.good_theta)   # a non-finite estimate: restart from the last finite one
        u = self._control_fn(self._ctx, y, e, adapting)
        if self._zref is not None:
            self._zref.insert(0, float(y_ref_counts))
            self._zref.pop()
        return u

    def native(self) -> dict | None:
        """Addresses for a compiled caller that steps the controller itself (the master's period
        loop, cosim/period_loop.py), or ``None`` with another estimator than the compiled RLS.

        Returns
        -------
        dict
            ``step``: ``pn_adaptive_step``; ``ctx``: its context (``pn_adaptive *``); ``theta``:
            the RLS estimate (2n doubles); ``P``: its covariance (2n x 2n, row-major); ``l``,
            ``p``: the compensator in use (doubles); ``nl``, ``np``: their lengths (ints). All
            are integer addresses, valid while this controller lives. A caller keeps
            :attr:`status` up to date through :meth:`set_adapting`.
        """
        if not self._ready or self._external:
            return None
        ffi, ctx = self._ffi, self._ctx
        m = 2 * self.config.n

        def address(x) -> int:
            return int(ffi.cast("uintptr_t", x))

        z = address(ffi.addressof(ctx, "rls")) + ffi.offsetof("pn_rls", "Z")
        return dict(step=address(self._lib.pn_adaptive_step), ctx=address(ctx), P=z, theta=z + 8 * m * m,
                    l=address(ctx.l), p=address(ctx.p), nl=address(ffi.addressof(ctx, "nl")),
                    np=address(ffi.addressof(ctx, "np")))

    @property
    def adapting(self) -> bool:
        """Whether the last :meth:`step` was at or after ``switch_time`` (``status["adapting"]``)."""
        return self._status["adapting"]

    def set_adapting(self, adapting: bool) -> None:
        """``status["adapting"]`` after steps made by a compiled caller (see :meth:`native`)."""
        self._status["adapting"] = bool(adapting)

    @property
    def good_theta(self) -> np.ndarray:
        """The last finite estimate ``[a1..an, b1..bn]``, the one the design uses (copy)."""
        return np.array(self._ffi.unpack(self._ctx.good, 2 * self.config.n))

    @property
    def phi(self) -> np.ndarray:
        """The regressor ``phi(k)`` of eq. 14 (copy)."""
        return self._phi.copy()

    # ------------------------------------------------------------------ recording
    @property
    def theta(self) -> np.ndarray:
        """Current estimate ``[a1..an, b1..bn]`` (copy)."""
        return self.rls.theta.copy()

    @property
    def l(self) -> np.ndarray:
        """Coefficients of ``L(q^-1)`` in use."""
        ctx = self._ctx
        return np.array(self._ffi.unpack(ctx.l, ctx.nl))

    @property
    def p(self) -> np.ndarray:
        """Coefficients of ``P(q^-1)`` in use [V/count]."""
        ctx = self._ctx
        return np.array(self._ffi.unpack(ctx.p, ctx.np))

    def recorded(self) -> tuple[list, list, list, list, float]:
        """What a recorded row holds of the controller, as Python floats: ``(theta, L, P,
        trace_terms, adapting)``: the values of :attr:`theta`, :attr:`l`, :attr:`p` and
        ``status["adapting"]`` without their copies into numpy arrays and the status dict (the
        recorder calls it at every recorded sample), and the terms whose ``np.add.reduce`` is
        :attr:`P_trace` exactly: the diagonal of the paper's RLS covariance (the recorder sums
        the rows' diagonals in one batch), ``[P_trace]`` for another estimator."""
        ctx = self._ctx
        th = self.rls.theta
        diag = self._P_diag
        return (th.tolist() if hasattr(th, "tolist") else list(th), self._l_view[:ctx.nl].tolist(),
                self._p_view[:ctx.np].tolist(), [self.rls.trace] if diag is None else diag.tolist(),
                float(self._status["adapting"]))

    @property
    def P_trace(self) -> float:
        """``trace(P)`` of the estimator."""
        return self.rls.trace
