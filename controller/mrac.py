"""Model-reference adaptive control tried first in the paper (section 6), done as the textbook does.

Indirect (self-tuning) model-following with partial zero cancellation, Astrom & Wittenmark,
*Adaptive Control* (2nd ed.), sec. 3.3 (Algorithm 3.1, minimum-degree pole placement) and ch. 5.
Every sample the RLS estimate of eq. 14 gives (shift-operator form of eq. 13, ``d0 = 1``)

    A(q) = q^n + a1 q^{n-1} + .. + an,        B(q) = b1 q^{n-1} + .. + bn.

1. **Factor** ``B = B+ B-``: ``B+`` (monic) collects the zeros that may be cancelled, those that
   are stable *and* well damped: ``|z| <= zero_radius`` and the equivalent continuous damping of
   ``z = exp(s Ts)``, ``zeta(z) = -Re(s) / |s|``, at least ``zeta_min``. Zeros outside the unit
   circle (e.g. the sampling zero near -3.7 of eq. 18's relative degree 3) and poorly damped
   ones near the negative real axis (ringing in ``u``) stay in ``B-``, with the gain ``b1``.
2. **Reference model** ``y_m = Bm / Am u_c`` with ``Am`` of degree ``n`` (the continuous pair
   ``wn``, ``zeta`` mapped with ``z = exp(s Ts)``; for ``n > 2`` further real poles at
   ``exp(-2 wn Ts)``) and ``Bm = beta B-``, ``beta = Am(1) / B-(1)`` (unit DC gain): the zeros that
   are not cancelled are *kept* in the reference model, so the controller never inverts them.
3. **Diophantine equation** ``A R' + B- S = Ao Am`` with ``deg S = n - 1``, ``deg R' = n - 1 -
   deg B+`` and the observer ``Ao = (q - observer_pole)^{n - 1 - deg B+}``; then ``R = R' B+`` and
   ``T = beta Ao``. Control law ``R(q) u = T(q) u_c - S(q) y`` (A&W eq. 3.7): the closed loop is
   ``y = B T / (A R + B S) u_c = beta B- / Am u_c`` (``B+`` and ``Ao`` cancel).

``u`` is clipped to ``+-u_limit`` and the clipped value enters the law's past, as the plant sees it.
Before ``switch_time`` the lead compensator runs (it runs in the background all the time, so the
switch is bumpless); after it the lead is used only when no design exists (``|b1| < b1_min``, or
``A`` and ``B-`` with a (near-)common factor, Sylvester condition above ``cond_max``):
``status["n_fallbacks"]``. ``status`` also holds the estimated zeros' largest magnitude
``max_zero``, ``zero_margin`` = ``1 - max_zero`` (distance of the outermost zero from the unit
circle, negative outside), ``n_cancelled`` (zeros in ``B+`` at the last design) and
``n_cancelling`` (samples at which at least one zero was cancelled).

The zero-cancelling one-step-ahead controller of the previous version (``B+ = B / b1``, i.e. all
zeros cancelled) is the special case in which every zero passes the test; the paper's failure
("unsuccessful ... unless the reference model was very slow", "possibly due to unstable zeros")
is what that controller does with an unstable zero, and what this one is designed not to do.
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

from common.constants import TS

from .arma import ArmaRegressor, check_order
from .compensator import PolynomialCompensator
from .lead import LeadCompensator
from .rls import RLS

__all__ = ["MRACConfig", "ModelReferenceAdaptive", "zero_damping", "factor_b", "mrac_design"]


@dataclass
class MRACConfig:
    """Settings of :class:`ModelReferenceAdaptive` (counts, volts, seconds).

    Attributes
    ----------
    n, forgetting, P0, theta0, dead_zone : see :class:`~controller.adaptive.AdaptiveConfig`.
    switch_time, Ts, u_limit, lead : as in ``AdaptiveConfig``.
    wn, zeta : float
        Reference model ``Am`` (continuous pair mapped with ``z = exp(s Ts)``) [rad/s], [-].
    zero_radius : float
        Largest zero magnitude of the estimated ``B`` that may be cancelled, ``(0, 1)``.
    zeta_min : float
        Smallest equivalent damping ``zeta(z)`` of a zero that may be cancelled (0.5: a zero on
        the negative real axis is cancelled only if ``|z| < 0.066``).
    observer_pole : float
        Root of the observer polynomial ``Ao`` in ``[0, 1)`` (0.7: a ~5 Hz observer at 91 Hz,
        faster than the reference models of interest and independent of them).
    b1_min : float
        Smallest ``|b1|`` [counts/V] accepted (dividing by a tiny ``b1`` is not control).
    cond_max : float
        Largest condition number of the Diophantine (Sylvester) matrix accepted.
    """

    n: int = 2
    forgetting: float = 0.98
    P0: float = 1e4
    theta0: tuple | None = None
    dead_zone: float = 0.0
    switch_time: float = 5.0
    Ts: float = TS
    wn: float = 2.0 * math.pi * 1.0
    zeta: float = 0.8
    u_limit: float = 10.0
    lead: LeadCompensator | tuple[float, float, float] = (0.05, 0.96, 0.6)   # or (K, z0, p0)
    zero_radius: float = 0.95
    zeta_min: float = 0.5
    observer_pole: float = 0.7
    b1_min: float = 1e-6
    cond_max: float = 1e10


def zero_damping(z: complex, Ts: float = 1.0) -> float:
    """Equivalent damping ``-Re(s)/|s|`` of ``z = exp(s Ts)`` (1 for ``0 <= z < 1``, <= 0 outside)."""
    z = complex(z)
    if abs(z) == 0.0:
        return 1.0
    s = cmath.log(z) / Ts
    return float(-s.real / abs(s)) if abs(s) > 0 else 0.0


def factor_b(b, zero_radius: float = 0.95, zeta_min: float = 0.5):
    """``B = B+ B-`` for ``B(q) = b1 q^{n-1} + .. + bn`` (Astrom & Wittenmark, sec. 3.3).

    Returns ``(bplus, bminus, zeros)``: monic ``B+`` with the zeros ``|z| <= zero_radius`` and
    ``zero_damping(z) >= zeta_min`` (conjugate pairs together), ``B-`` (leading coefficient
    ``b1``) with the others, and all zeros of ``B``; coefficient arrays highest power first.
    """
    b = np.asarray(b, float)
    zeros = np.roots(b) if b.size > 1 else np.zeros(0, complex)
    keep_plus = [z for z in zeros if abs(z) <= zero_radius and zero_damping(z) >= zeta_min]
    rest = [z for z in zeros if not (abs(z) <= zero_radius and zero_damping(z) >= zeta_min)]
    bplus = np.real(np.poly(keep_plus)) if keep_plus else np.ones(1)
    bminus = b[0] * (np.real(np.poly(rest)) if rest else np.ones(1))
    return bplus, bminus, zeros


def _sylvester_solve(a, bm, c, dr: int, ds: int, cond_max: float):
    """Solve ``a r + bm s = c`` with monic ``r`` of degree ``dr``, ``s`` of degree ``ds``."""
    nu = dr + ds + 1                     # unknowns r1..r_dr, s0..s_ds
    deg_c = len(c) - 1
    M = np.zeros((deg_c + 1, nu))
    rhs = np.array(c, float).copy()
    # a * q^dr (the monic part of r) moved to the right-hand side
    rhs[: len(a)] -= a
    for j in range(dr):                  # r_{j+1} multiplies a * q^{dr - 1 - j}
        M[j + 1: j + 1 + len(a), j] = a
    off = deg_c - (len(bm) - 1 + ds)
    for j in range(ds + 1):              # s_j multiplies bm * q^{ds - j}
        M[off + j: off + j + len(bm), dr + j] = bm
    M, rhs = M[1:], rhs[1:]              # the leading coefficient matches by construction
    if M.shape[0] != nu:
        raise ValueError("degree mismatch in the Diophantine equation")
    cond = np.linalg.cond(M)
    if not (cond < cond_max):
        raise np.linalg.LinAlgError(f"A and B- (nearly) share a factor: cond = {cond:.3g}")
    x = np.linalg.solve(M, rhs)
    return np.r_[1.0, x[:dr]], x[dr:], cond


def mrac_design(a, b, am, zero_radius=0.95, zeta_min=0.5, observer_pole=0.7, cond_max=1e10):
    """Algorithm 3.1 of Astrom & Wittenmark for ``A = [1, a1..an]``, ``B = [b1..bn]``.

    Returns a dict with ``R`` (monic, degree ``n - 1``), ``S`` (degree ``n - 1``), ``T`` (degree
    ``deg Ao``), ``Bplus``, ``Bminus``, ``beta``, ``zeros`` and ``cond``; highest power first.
    """
    a_full = np.r_[1.0, np.asarray(a, float)]
    n = a_full.size - 1
    bplus, bminus, zeros = factor_b(b, zero_radius, zeta_min)
    dplus = bplus.size - 1
    d_ao = n - 1 - dplus
    ao = np.real(np.poly([observer_pole] * d_ao)) if d_ao > 0 else np.ones(1)
    c = np.convolve(ao, am)
    rp, s, cond = _sylvester_solve(a_full, bminus, c, d_ao, n - 1, cond_max)
    beta = float(np.sum(am) / np.sum(bminus))
    return {"R": np.convolve(rp, bplus), "S": s, "T": beta * ao, "Bplus": bplus,
            "Bminus": bminus, "beta": beta, "zeros": zeros, "cond": cond}


class ModelReferenceAdaptive:
    """Indirect MRAC with ``B = B+ B-`` (module docstring).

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
        if not (0.0 <= c.observer_pole < 1.0):
            raise ValueError(f"config.observer_pole must be in [0, 1), got {c.observer_pole!r}")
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
            poles = [zd, zd.conjugate()]
        else:
            r = math.sqrt(c.zeta ** 2 - 1)
            poles = [math.exp(-c.wn * (c.zeta - r) * c.Ts), math.exp(-c.wn * (c.zeta + r) * c.Ts)]
        poles = (poles + [math.exp(-2.0 * c.wn * c.Ts)] * max(0, n - 2))[:n] if n >= 2 \
            else [math.exp(-c.wn * c.Ts)]
        self.am = np.real(np.poly(poles))             # Am(q), degree n, monic
        self.am1 = float(self.am[1])
        self.am2 = float(self.am[2]) if n >= 2 else 0.0
        self.regressor = ArmaRegressor(n)
        self._y = [0.0] * n     # y(k), y(k-1), ..
        self._u = [0.0] * n     # u(k-1), u(k-2), ..
        self._r = [0.0] * n     # u_c(k), u_c(k-1), ..
        self._k = 0
        self.design = None
        self.status = dict(n_updates=0, n_fallbacks=0, max_zero=math.nan, zero_margin=math.nan,
                           zero_damping=math.nan, n_cancelled=0, n_cancelling=0, adapting=False)
        self._ready = True
        return self

    def _design(self, th):
        c, n = self.config, self.config.n
        if abs(th[n]) < c.b1_min:
            raise np.linalg.LinAlgError("|b1| below b1_min")
        return mrac_design(th[:n], th[n:], self.am, c.zero_radius, c.zeta_min, c.observer_pole,
                           c.cond_max)

    def step(self, t: float, y_counts: float, y_ref_counts: float) -> float:
        """One control period: returns ``u(k)`` [V] for ``y(k)``, ``u_c(k) = y_d(k)`` [counts]."""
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
        self._r.insert(0, r)
        self._r.pop()
        e = y - r
        u = self._lead.output(e)
        adapting = t >= c.switch_time
        st["adapting"] = adapting
        if adapting:
            try:
                d = self._design(self.rls.theta)
            except (np.linalg.LinAlgError, ValueError):
                d = None
            if d is not None:
                zeros = d["zeros"]
                mz = float(np.abs(zeros).max()) if zeros.size else 0.0
                st["max_zero"], st["zero_margin"] = mz, 1.0 - mz
                st["zero_damping"] = min((zero_damping(z) for z in zeros), default=1.0)
                st["n_cancelled"] = d["Bplus"].size - 1
                st["n_cancelling"] += int(d["Bplus"].size > 1)
                # R(q) u(k) = T(q) u_c(k) - S(q) y(k), all of degree <= n - 1 (A&W eq. 3.7)
                R, S = d["R"], d["S"]
                T = np.r_[np.zeros(n - d["T"].size), d["T"]]
                acc = 0.0
                for i in range(n):
                    acc += T[i] * self._r[i] - S[i] * self._y[i]
                for i in range(1, n):
                    acc -= R[i] * self._u[i - 1]
                u_mr = acc / R[0]
                if math.isfinite(u_mr):
                    u = min(max(u_mr, -c.u_limit), c.u_limit)
                    st["n_updates"] += 1
                    self.design = d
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
