"""Indirect adaptive pole placement of section 6 (self-tuning regulator).

Every sample: RLS update (eq. 16-17) of the ARMA model (eq. 13-14), Diophantine solve
(eq. 19-20) and a new compensator (eq. 12). A fixed lead runs until ``switch_time`` while the
estimator already learns from the closed-loop data, as in the paper's experiments (Fig. 6-7).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.constants import TS

from .arma import ArmaRegressor, check_order
from .compensator import PolynomialCompensator
from .diophantine import DEFAULT_COND_MAX, CommonFactorError, DiophantineSolver, desired_polynomial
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

    Notes
    -----
    Safeguards (the controller never emits NaN):

    * ill-conditioned Sylvester matrix (``cond > cond_max``, near common factor of A and B):
      keep the last good compensator, ``status["n_fallbacks"] += 1``;
    * non-finite estimate: restart RLS from the last finite estimate, keep the compensator;
    * non-finite output: reset the compensator to the lead and output 0 V.
    """

    def __init__(self, config: AdaptiveConfig | None = None):
        self.config = config or AdaptiveConfig()
        self._ready = False

    def setup(self) -> "AdaptivePolePlacement":
        """Validate the configuration and allocate the estimator, solver and compensator."""
        c = self.config
        n = check_order(c.n, "config.n", 8)
        if n < 2:
            raise ValueError("config.n must be >= 2 so that the dominant pair can be placed")
        if not (c.Ts > 0 and math.isfinite(c.Ts)):
            raise ValueError(f"config.Ts must be > 0 [s], got {c.Ts!r}")
        if not (c.u_limit > 0):
            raise ValueError(f"config.u_limit must be > 0 [V], got {c.u_limit!r}")
        if not (c.switch_time >= 0):
            raise ValueError(f"config.switch_time must be >= 0 [s], got {c.switch_time!r}")
        if c.estimator == "rls":
            self.rls = RLS(n, c.forgetting, c.P0, c.theta0, c.dead_zone, c.cov_max)
        else:
            self.rls = make_estimator(c.estimator, n, c.Ts, forgetting=c.forgetting, P0=c.P0,
                                      theta0=c.theta0, **(c.estimator_options or {}))
        m = getattr(self.rls, "reference_lags", 0)
        # reference samples [y_d(k-1), y_d(k-2), ..] aligned with the regressor phi(k-1)
        self._zref = [0.0] * m if m else None
        self.solver = DiophantineSolver(n, c.cond_max)
        self.a_star = desired_polynomial(n, c.Ts, c.wn, c.zeta, c.fast_pole)
        lead = c.lead
        if isinstance(lead, LeadCompensator):
            self.lead = lead
        else:
            try:
                K, z0, p0 = lead
            except (TypeError, ValueError):
                raise ValueError(
                    "config.lead must be a LeadCompensator or a tuple (K, z0, p0)"
                ) from None
            self.lead = LeadCompensator(K, z0, p0)
        self.regressor = ArmaRegressor(n)
        self.comp = PolynomialCompensator(self.lead.l, self.lead.p, history=n,
                                          u_limit=c.u_limit)
        self._good_theta = self.rls.theta.tolist()   # last finite estimate
        self._l = self.lead.l
        self._p = self.lead.p
        self._k = 0
        self.status = dict(n_updates=0, n_fallbacks=0, n_nonfinite=0, last_cond=math.nan,
                           adapting=False)
        self.estimating = True
        self._fused = self._fused_setup()
        self._ready = True
        return self

    def _fused_setup(self):
        """The compiled step (controller/c/kernels.c ``pneumo_adaptive_step``) for the paper's RLS:
        one call per sample, the same operations in the same order as :meth:`step`'s Python body
        (bit-identical, tested); ``None`` (the Python body) for other estimators or without a C
        compiler."""
        import ctypes

        from . import kernels

        lib = kernels.load()
        rls, solver = self.rls, self.solver
        n = self.config.n
        if (lib is None or not isinstance(rls, RLS) or rls._kfn is None or solver._kfn is None
                or n > kernels.PN_MAXN or self.comp._hist > kernels.PN_MAXN):
            return None
        ctx = kernels.AdaptCtx()
        ctx.rls = ctypes.addressof(rls._ctx)
        ctx.dio = ctypes.addressof(solver._kctx)
        ctx.n = n
        ctx.phi = self.regressor._phi.ctypes.data
        self._k_astar = np.ascontiguousarray(self.a_star, dtype=float)
        ctx.a_star = self._k_astar.ctypes.data
        ctx.cond_max = solver.cond_max
        ctx.u_limit = self.comp.u_limit
        for i, v in enumerate(self._good_theta):
            ctx.good[i] = v
        ll, pp = list(self.lead.l), list(self.lead.p)
        for i, v in enumerate(ll):
            ctx.l[i] = ctx.lead_l[i] = v
        for i, v in enumerate(pp):
            ctx.p[i] = ctx.lead_p[i] = v
        ctx.nl = ctx.nl0 = len(ll)
        ctx.np = ctx.np0 = len(pp)
        ctx.H = self.comp._hist
        ctx.last_cond = math.nan
        self._kctx = ctx
        self._kaddr = ctypes.addressof(ctx)
        self._ku = ctypes.c_double()
        self._kuaddr = ctypes.addressof(self._ku)
        self._kstep = lib.pneumo_adaptive_step
        return ctx

    @property
    def status(self) -> dict:
        """Counters: ``n_updates`` (compensator redesigns), ``n_fallbacks``, ``n_nonfinite``,
        ``last_cond``, ``adapting``."""
        st = self._status
        f = getattr(self, "_fused", None)
        if f is not None:
            st["n_updates"], st["n_fallbacks"], st["n_nonfinite"] = f.n_updates, f.n_fallbacks, f.n_nonfinite
            st["last_cond"] = f.last_cond
        return st

    @status.setter
    def status(self, value: dict) -> None:
        self._status = value

    def set_design(self, wn: float | None = None, zeta: float | None = None) -> None:
        """Change the dominant closed-loop pair (a timed event); the next sample solves eq. 20 for it."""
        c = self.config
        if wn is not None:
            c.wn = float(wn)
        if zeta is not None:
            c.zeta = float(zeta)
        self.a_star = desired_polynomial(c.n, c.Ts, c.wn, c.zeta, c.fast_pole)
        if getattr(self, "_fused", None) is not None:
            self._k_astar = np.ascontiguousarray(self.a_star, dtype=float)
            self._fused.a_star = self._k_astar.ctypes.data

    # ------------------------------------------------------------------ per-sample work
    def step(self, t: float, y_counts: float, y_ref_counts: float) -> float:
        """One control period.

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
        if self._fused is not None:
            adapting = t >= self.config.switch_time
            self._status["adapting"] = adapting
            self._kstep(self._kaddr, y, e, self._k > 0 and self.estimating, adapting, self._kuaddr)
            self._k += 1
            return self._ku.value
        rls, st = self.rls, self.status
        if self._k > 0 and self.estimating:
            # eq. 16-17; a Python sum of the list is non-finite iff some entry is (and cheaper
            # than numpy's isfinite + all, or even theta.sum(), on 2n <= 16 entries).
            if self._zref is None:
                tl = rls.update(self.regressor.phi, y).tolist()
            else:
                tl = rls.update(self.regressor.phi, y, self._zref).tolist()
            if not math.isfinite(sum(tl)):
                rls.reset(self._good_theta)
                st["n_nonfinite"] += 1
            else:
                self._good_theta = tl
        adapting = t >= self.config.switch_time
        st["adapting"] = adapting
        if adapting:
            try:
                # eq. 19-20 for x = [l0..l_{n-1}, p0..p_{n-1}] of eq. 12.
                l, p, _ = self.solver.solve_coefficients(self._good_theta, self.a_star)
                if math.isfinite(sum(l) + sum(p)):
                    self.comp.set_coefficients_unchecked(l, p)
                    self._l, self._p = l, p
                    st["n_updates"] += 1
                else:
                    st["n_fallbacks"] += 1
            except CommonFactorError:
                st["n_fallbacks"] += 1
            st["last_cond"] = self.solver.last_cond
        u = self.comp.output(e)
        if not math.isfinite(u):
            self.comp.reset()
            self.comp.set_coefficients(self.lead.l, self.lead.p)
            self._l, self._p = self.lead.l, self.lead.p
            st["n_nonfinite"] += 1
            u = 0.0
        self.comp.commit(e, u)
        self.regressor.push(y, u)
        if self._zref is not None:
            self._zref.insert(0, float(y_ref_counts))
            self._zref.pop()
        self._k += 1
        return u

    # ------------------------------------------------------------------ recording
    @property
    def theta(self) -> np.ndarray:
        """Current estimate ``[a1..an, b1..bn]`` (copy)."""
        return self.rls.theta.copy()

    @property
    def l(self) -> np.ndarray:
        """Coefficients of ``L(q^-1)`` in use."""
        f = self._fused
        return np.array(f.l[:f.nl]) if f is not None else np.array(self._l)

    @property
    def p(self) -> np.ndarray:
        """Coefficients of ``P(q^-1)`` in use [V/count]."""
        f = self._fused
        return np.array(f.p[:f.np]) if f is not None else np.array(self._p)

    @property
    def P_trace(self) -> float:
        """``trace(P)`` of the estimator."""
        return self.rls.trace
