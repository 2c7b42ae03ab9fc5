"""Model-reference adaptive control tried first in the paper (section 6).

Indirect one-step-ahead model-reference control (Goodwin & Sin, *Adaptive Filtering, Prediction
and Control*, ch. 5; Astrom & Wittenmark, *Adaptive Control*, zero-cancelling MRAS): with the RLS
estimate of eq. 14 the input is chosen so that the predicted output follows the reference model

    y(k+1) = -am1 y(k) - am2 y(k-1) + bm0 r(k),   bm0 = 1 + am1 + am2 (unit DC gain),

i.e. ``u(k) = [bm0 r(k) - am1 y(k) - am2 y(k-1) + sum_i a_i y(k+1-i) - sum_{i>=2} b_i u(k+1-i)] / b1``.

This cancels *all* zeros of ``B``: the closed-loop input obeys ``B(q^-1) u = ...``. A zero-order
hold on a plant with relative degree 3 (eq. 18) creates a sampling zero near ``-3.7`` for fast
sampling, so the cancellation makes ``u`` grow without bound — the failure the paper reports
("unsuccessful ... unless the reference model was very slow", possibly "due to unstable zeros").
The guard: the zeros of the estimated ``B`` are computed every sample, and if any lies outside
``zero_radius`` the controller refuses to cancel and falls back to the lead compensator (which
runs in the background all the time, so the switch is bumpless). ``status["n_fallbacks"]`` counts
those samples.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .arma import ArmaRegressor, check_order
from .compensator import PolynomialCompensator
from .lead import LeadCompensator
from .rls import RLS

__all__ = ["MRACConfig", "ModelReferenceAdaptive"]


@dataclass
class MRACConfig:
    """Settings of :class:`ModelReferenceAdaptive` (counts, volts, seconds).

    Attributes
    ----------
    n, forgetting, P0, theta0, dead_zone : see :class:`~controller.adaptive.AdaptiveConfig`.
    switch_time, Ts, u_limit, lead : as in ``AdaptiveConfig``.
    wn, zeta : float
        Reference model (continuous pair mapped with ``z = exp(s Ts)``) [rad/s], [-].
    zero_radius : float
        Largest zero magnitude of the estimated ``B`` that may be cancelled, ``(0, 1)``.
    b1_min : float
        Smallest ``|b1|`` [counts/V] accepted (dividing by a tiny ``b1`` is not control).
    """

    n: int = 2
    forgetting: float = 0.98
    P0: float = 1e4
    theta0: tuple | None = None
    dead_zone: float = 0.0
    switch_time: float = 5.0
    Ts: float = 1.0 / 91.0
    wn: float = 2.0 * math.pi * 1.0
    zeta: float = 0.8
    u_limit: float = 10.0
    lead: object = (0.05, 0.96, 0.6)
    zero_radius: float = 0.95
    b1_min: float = 1e-6


class ModelReferenceAdaptive:
    """Indirect one-step-ahead MRAC with a guard against cancelling unstable zeros.

    ``ctrl = ModelReferenceAdaptive(MRACConfig(...)).setup()``; every sample
    ``u = ctrl.step(t, y_counts, y_ref_counts)`` [V].
    """

    def __init__(self, config: MRACConfig | None = None):
        self.config = config or MRACConfig()
        self._ready = False

    def setup(self) -> "ModelReferenceAdaptive":
        c = self.config
        n = check_order(c.n, "config.n", 8)
        if not (0.0 < c.zero_radius < 1.0):
            raise ValueError(f"config.zero_radius must be in (0, 1), got {c.zero_radius!r}")
        if not (c.wn > 0 and c.wn * c.Ts < math.pi and 0 < c.zeta):
            raise ValueError("config.wn must be in (0, pi/Ts) rad/s and config.zeta > 0")
        if not (c.u_limit > 0):
            raise ValueError(f"config.u_limit must be > 0 [V], got {c.u_limit!r}")
        self.rls = RLS(n, c.forgetting, c.P0, c.theta0, c.dead_zone)
        lead = c.lead
        if not isinstance(lead, LeadCompensator):
            try:
                lead = LeadCompensator(*lead)
            except TypeError:
                raise ValueError("config.lead must be a LeadCompensator or (K, z0, p0)") from None
        self.lead = lead
        self._lead = PolynomialCompensator(lead.l, lead.p, u_limit=c.u_limit)
        if c.zeta < 1:
            zd = np.exp(complex(-c.zeta * c.wn, c.wn * math.sqrt(1 - c.zeta ** 2)) * c.Ts)
            am = np.real(np.poly([zd, zd.conjugate()]))
        else:
            r = math.sqrt(c.zeta ** 2 - 1)
            am = np.poly([math.exp(-c.wn * (c.zeta - r) * c.Ts),
                          math.exp(-c.wn * (c.zeta + r) * c.Ts)])
        self.am1, self.am2 = float(am[1]), float(am[2])
        self.bm0 = 1.0 + self.am1 + self.am2
        self.regressor = ArmaRegressor(n)
        self._y = [0.0] * (n + 1)   # y(k), y(k-1), ...
        self._u = [0.0] * (n + 1)   # u(k-1), u(k-2), ...
        self._k = 0
        self.status = dict(n_updates=0, n_fallbacks=0, max_zero=math.nan, adapting=False,
                           cancelling=False)
        self._ready = True
        return self

    def max_zero(self, b) -> float:
        """Largest magnitude of the zeros of ``b1 z^{n-1} + .. + bn`` (inf if ``b1`` ~ 0)."""
        b = np.asarray(b, float)
        if abs(b[0]) < self.config.b1_min:
            return math.inf
        if b.size == 1:
            return 0.0
        return float(np.abs(np.roots(b)).max())

    def step(self, t: float, y_counts: float, y_ref_counts: float) -> float:
        """One control period: returns ``u(k)`` [V] for ``y(k)``, ``y_d(k)`` [counts]."""
        if not self._ready:
            raise ValueError("call setup() before step()")
        c, st = self.config, self.status
        y, r = float(y_counts), float(y_ref_counts)
        if not (math.isfinite(y) and math.isfinite(r)):
            raise ValueError("y_counts and y_ref_counts must be finite")
        n = c.n
        if self._k > 0:
            th = self.rls.update(self.regressor.phi, y)
            if not np.all(np.isfinite(th)):
                self.rls.reset()
        self._y.insert(0, y)
        self._y.pop()
        e = y - r
        u_lead = self._lead.output(e)
        u = u_lead
        adapting = t >= c.switch_time
        st["adapting"] = adapting
        st["cancelling"] = False
        if adapting:
            th = self.rls.theta
            a, b = th[:n], th[n:]
            mz = self.max_zero(b)
            st["max_zero"] = mz
            if mz <= c.zero_radius:
                acc = self.bm0 * r - self.am1 * self._y[0] - self.am2 * self._y[1]
                for i in range(n):
                    acc += a[i] * self._y[i]
                for i in range(1, n):
                    acc -= b[i] * self._u[i - 1]
                u_mr = acc / b[0]
                if math.isfinite(u_mr):
                    u = min(max(u_mr, -c.u_limit), c.u_limit)
                    st["n_updates"] += 1
                    st["cancelling"] = True
                else:
                    st["n_fallbacks"] += 1
            else:
                st["n_fallbacks"] += 1
        self._lead.commit(e, u)
        self._u.insert(0, u)
        self._u.pop()
        self.regressor.push(y, u)
        self._k += 1
        return u

    @property
    def theta(self) -> np.ndarray:
        return self.rls.theta.copy()
