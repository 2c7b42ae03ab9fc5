"""Prediction-error estimator of section 5's model (``J_hat``, ``tau``) through a quantising encoder.

The model (eq. 18, :func:`~controller.arma.reduced_arma`) is ``A(q^-1) y = g B1(q^-1; p) u`` with
``A = (1 - q^-1)^2 (1 - p q^-1)``, ``p = exp(-Ts / tau)``, ``g = 1 / J_hat`` and ``B1`` the
``b_i`` of eq. 18 for ``J_hat = 1``. The encoder reads ``y_m = y - w`` (truncation: ``w`` uniform
on ``[0, 1)`` count, mean 1/2, variance 1/12, nearly white while the arm moves).

Why not the equation error of eq. 15: ``A y_m - B u = -A w`` has the variance
``(1 + a1^2 + a2^2 + a3^2) / 12 ~ 0.9 count^2`` while the second difference of a 70-count, 1 Hz
position is 0.33 count: the regression is mostly quantisation noise, and in closed loop that
noise is correlated with ``u`` (issue 19). This estimator minimises instead the prediction error
of the model with the fixed noise model ``H = F / (1 - q^-1)^2`` (Ljung, *System Identification*,
2nd ed., 1999, sec. 3.2 and 7.2; a Box-Jenkins structure with ``H`` not estimated)::

    eps(k) = (1 - q^-1)^2 / F(q^-1) y_m(k) - g B1(q^-1; p) / (F(q^-1) (1 - p q^-1)) u(k) - c

with ``F = (1 - f q^-1)^2``, ``f = exp(-2 pi f_c Ts)``. At the true ``(p, g)`` the residual is
``-(1 - q^-1)^2 / F w``: the quantisation error high-passed at ``f_c``, i.e. nearly the white
``w`` itself (output-error-like, variance ~1/12), while the plant's response keeps its size above
``f_c``. The double integrator is cancelled by the differencing of ``y_m`` and never simulated
open loop (an output-error fit of a double integrator drifts), the truncation mean 1/2 and any
constant offset of ``y_m`` are removed by it exactly, and a constant input offset (gravity) gives
the constant ``c``, estimated with ``g``. Since ``w(k)`` is (nearly) white and ``u`` reaches ``y``
one sample later, the residual is (nearly) uncorrelated with the filtered past inputs, so the
estimate is consistent in closed loop as well (the direct method, Ljung sec. 13.4), unlike
equation-error LS.

For each ``p`` the criterion is quadratic in ``(g, c)`` (variable projection, Golub & Pereyra,
SIAM J. Numer. Anal. 10, 1973): the filtered input is run for a fixed grid of ``tau`` (log-spaced
over ``tau_bounds``) side by side, vectorised, and the exponentially weighted sums (forgetting
``lambda`` as in eq. 15) give ``V(tau)`` and ``g(tau)`` on the grid in closed form every sample;
``tau`` is the parabolic refinement of the grid minimum in ``ln tau``. A minimum on the first or
last grid point is reported as :attr:`at_bound`.

With ``damping`` (estimator ``"pem-damped"``) the model is section 5's with a viscous term,
``counts'' = v / J_hat - a counts'`` behind the same lag (``a`` [1/s] = damping / inertia;
``a = 0`` is eq. 18): ``A = (1 - q^-1)(1 - d q^-1)(1 - p q^-1)``, ``d = exp(-a Ts)``, and ``B``
the ZOH zeros of ``1 / (s (s + a) (tau s + 1))`` (:func:`damped_arma`). The grid is then over
``(tau, a)`` and the differencing of ``y_m`` is ``(1 - q^-1)(1 - d q^-1)``. The built-in plant
linearised at midstroke has such a pole (-8.8 rad/s, beside the pressure loop's -63 rad/s)
that section 5's model leaves out.

Runs use the compiled estimator (:mod:`controller.pem_kernel`, ``controller/c/pem.c``); this
module keeps the arithmetic in Python (:class:`ReferencePEM`) as the oracle it is tested against,
with the settings (:func:`settings`) and the model (:func:`damped_arma`) both share.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from common.constants import TS

from .arma import reduced_arma

__all__ = ["ReferencePEM", "PEMSettings", "settings", "damped_arma", "DAMPING_GRID"]

#: Grid of the damping rate ``a`` [1/s] of ``"pem-damped"`` (``a = 0``: section 5's model). No
#: negative values: in the lead loop on the exact section-5 plant a grid down to -1 1/s (and 41 tau
#: points) found a = -0.5, tau = 1.5 ms instead of a = 0, tau = 14.1 ms (both add phase lag at the
#: one 1 Hz sine).
DAMPING_GRID = (0.0, 0.5, 1.0, 2.0, 3.0, 4.5, 6.5, 9.0, 12.5, 17.0, 23.0, 30.0)


def damped_arma(J_hat: float, tau: float, a: float, Ts: float):
    """``([a1, a2, a3], [b1, b2, b3])`` of the ZOH of ``1 / (J_hat s (s + a) (tau s + 1))``.

    ``a = 0`` is eq. 18 (:func:`~controller.arma.reduced_arma`). The denominator is
    ``(1 - q^-1)(1 - exp(-a Ts) q^-1)(1 - exp(-Ts/tau) q^-1)``; ``B`` from the first three Markov
    parameters ``h_k = y(k Ts) - y((k-1) Ts)`` of the ZOH (``y`` the continuous step response,
    :func:`_step_position`): ``b1 = h1``, ``b2 = h2 + a1 h1``, ``b3 = h3 + a1 h2 + a2 h1``.
    """
    if a == 0.0:
        return reduced_arma(J_hat, tau, Ts)
    b = 1.0 / tau
    y = [_step_position(a, b, k * Ts) for k in range(4)]
    h1, h2, h3 = y[1] - y[0], y[2] - y[1], y[3] - y[2]
    d, p = math.exp(-a * Ts), math.exp(-Ts / tau)
    a1, a2, a3 = -(1.0 + d + p), d + p + d * p, -d * p
    return np.array([a1, a2, a3]), np.array([h1, h2 + a1 * h1, h3 + a1 * h2 + a2 * h1]) / J_hat


def _phi2(z: float) -> float:
    """``(e^z - 1 - z) / z^2``, accurate near 0."""
    if abs(z) < 1e-4:
        return 0.5 + z / 6.0 + z * z / 24.0
    return (math.expm1(z) - z) / (z * z)


def _psi1(c: float, t: float) -> float:
    """``int_0^t exp(-c (t - s)) ds = (1 - exp(-c t)) / c``."""
    return t if c * t == 0.0 else -math.expm1(-c * t) / c


def _step_position(a: float, b: float, t: float) -> float:
    """Unit-step response at ``t`` of ``y'' = f - a y'``, ``f' = b (u - f)`` from rest.

    ``f = 1 - exp(-b t)``, ``y' = psi1(a, t) - exp(-b t) psi1(a - b, t)`` and
    ``y = t^2 phi2(-a t) - (psi1(b, t) - psi1(a, t)) / (a - b)``, written with ``expm1`` so that
    small ``a`` and ``a`` near ``b`` keep their digits (an exact ZOH; scipy's expm loses ~1e-6 here
    for tau near 0.1 Ts)."""
    p1 = t * t * _phi2(-a * t)
    d = a - b
    if abs(d) > 1e-6 * max(abs(a), abs(b)):
        p2 = (_psi1(b, t) - _psi1(a, t)) / d
    else:                                   # a -> b: minus the derivative of psi1 in c
        c = 0.5 * (a + b)
        p2 = -(t * math.exp(-c * t) - _psi1(c, t)) / c
    return p1 - p2


class PEMSettings(NamedTuple):
    """The checked settings of a prediction-error estimator (:func:`settings`); SI units."""

    Ts: float
    forgetting: float
    P0: float
    tau0: float
    J0: float
    tau_bounds: tuple
    xs: tuple            # ln tau grid [ln s], log-spaced over tau_bounds
    f_c: float
    f: float             # exp(-2 pi f_c Ts): the noise model's pole
    damping: bool
    damping_grid: tuple  # a [1/s]: DAMPING_GRID with damping, (0.0,) without
    warmup: int
    min_samples: float


def settings(n: int = 3, Ts: float = TS, forgetting: float = 0.999, P0: float = 1.0, tau0: float = 0.01,
             J0: float = 2e-4, tau_bounds=None, grid: int = 121, f_c: float = 4.0, damping: bool = False,
             warmup: int | None = None, min_samples: float | None = None) -> PEMSettings:
    """Check the settings of :class:`ReferencePEM` (same parameters) and fill in the defaults.

    Both implementations take their settings from here: the Python oracle and the compiled
    estimator (:mod:`controller.pem_kernel`).

    Raises
    ------
    ValueError
        One line naming the bad setting and its valid range.
    """
    if n != 3:
        raise ValueError(f"the structured model of section 5 is third order: n must be 3, got {n!r}")
    lam = float(forgetting)
    if not (0.0 < lam <= 1.0):
        raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
    if not (float(Ts) > 0 and math.isfinite(Ts)):
        raise ValueError(f"Ts must be a finite number > 0 [s], got {Ts!r}")
    if not (float(P0) > 0 and math.isfinite(P0)):
        raise ValueError(f"P0 must be a finite number > 0, got {P0!r}")
    for name, v in (("tau0", tau0), ("J0", J0)):
        if not (float(v) > 0 and math.isfinite(v)):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    if not (int(grid) >= 5):
        raise ValueError(f"grid must be >= 5 points, got {grid!r}")
    Ts = float(Ts)
    if not (0.0 < float(f_c) < 0.25 / Ts):
        raise ValueError(f"f_c must be in (0, {0.25 / Ts:.3g}) Hz, got {f_c!r}")
    lo, hi = tau_bounds if tau_bounds is not None else (0.1 * Ts, 30.0 * Ts)
    if not (0 < lo < hi and math.isfinite(hi)):
        raise ValueError(f"tau_bounds must satisfy 0 < lo < hi [s], got {tau_bounds!r}")
    f = math.exp(-2.0 * math.pi * float(f_c) * Ts)
    xs = np.linspace(math.log(lo), math.log(hi), int(grid))
    return PEMSettings(
        Ts=Ts, forgetting=lam, P0=float(P0), tau0=float(tau0), J0=float(J0), tau_bounds=(float(lo), float(hi)),
        xs=tuple(xs.tolist()), f_c=float(f_c), f=f, damping=bool(damping),
        damping_grid=DAMPING_GRID if damping else (0.0,),
        warmup=int(round(4.0 / (1.0 - f))) if warmup is None else int(warmup),
        min_samples=(min(200.0, 0.5 / (1.0 - lam)) if lam < 1.0 else 200.0)
        if min_samples is None else float(min_samples))


class ReferencePEM:
    """Recursive prediction-error estimator of ``(J_hat, tau)`` (and ``a`` with ``damping``),
    returning eq. 14's theta: the Python arithmetic, the oracle of the compiled estimator
    (:class:`controller.pem_kernel.StructuredPEM`, the one runs use; tests/test_pem_kernel.py).

    Parameters
    ----------
    n : int
        Must be 3 (the structured model is third order).
    Ts : float
        Sampling interval [s] (1/91 s).
    forgetting : float, default 0.999
        ``lambda`` of eq. 15 in ``(0, 1]``; memory ``1 / (1 - lambda)`` samples (0.999: 11 s).
    P0 : float, default 1.0
        Prior relative variance of ``tau`` and of ``J_hat`` (``P`` before data).
    tau0, J0 : float
        Prior ``tau0`` [s] and ``J0`` [V s^2 / count], returned until the data determine the
        estimate.
    tau_bounds : (float, float), default (0.1 Ts, 30 Ts)
        Search range of ``tau`` [s] (the grid's ends).
    grid : int, default 121
        Number of grid points of ``tau`` (log-spaced).
    f_c : float, default 4.0
        Corner frequency [Hz] of the noise model's high pass ``(1 - q^-1)^2 / F``.
    damping : bool, default False
        Estimate the damping rate ``a`` as well (grid :data:`DAMPING_GRID`, module notes).
    warmup : int, optional
        Samples skipped at the start while the filters settle (default ``4 / (1 - f)``).
    min_samples : float, optional
        Effective number of samples (``sum lambda^(N-k)``) before the estimate leaves the prior
        (default ``min(200, 0.5 / (1 - lambda))``: 200 at 0.999, 25 at 0.98).
    """

    reference_lags = 0

    def __init__(self, n: int = 3, Ts: float = TS, forgetting: float = 0.999,
                 P0: float = 1.0, tau0: float = 0.01, J0: float = 2e-4, tau_bounds=None,
                 grid: int = 121, f_c: float = 4.0, damping: bool = False, warmup: int | None = None,
                 min_samples: float | None = None):
        cfg = settings(n, Ts, forgetting, P0, tau0, J0, tau_bounds, grid, f_c, damping, warmup, min_samples)
        self.n, self.Ts, self.forgetting, self.P0 = 3, cfg.Ts, cfg.forgetting, cfg.P0
        self.tau_bounds, self.damping, self.f = cfg.tau_bounds, cfg.damping, cfg.f
        self.warmup, self.min_samples = cfg.warmup, cfg.min_samples
        self._xs = np.array(cfg.xs)                       # x = ln tau
        self._as = np.array(cfg.damping_grid)
        nx = self._xs.size
        # flattened grid, index = j * nx + i (i: tau, j: a)
        self._x = np.tile(self._xs, self._as.size)
        self._a = np.repeat(self._as, nx)
        # libm's exp (math.exp), not numpy's: numpy's SIMD exp differs in the last bit on some
        # CPUs, and the compiled estimator (controller/c/pem.c) calls libm
        taus = [math.exp(x) for x in self._x]
        p = np.array([math.exp(-self.Ts / t) for t in taus])
        self._dg = np.array([math.exp(-a * self.Ts) for a in self._a])
        self._beta = np.array([damped_arma(1.0, t, float(a), self.Ts)[1]
                               for t, a in zip(taus, self._a)]).T          # (3, G)
        f = self.f
        # 1 / (F (1 - p q^-1)): s(k) = c1 s(k-1) + c2 s(k-2) + c3 s(k-3) + u(k)
        self._c = np.array([2 * f + p, -(f * f + 2 * f * p), f * f * p])
        self._tau0, self._J0 = cfg.tau0, cfg.J0
        self.reset()

    # ------------------------------------------------------------------ model
    def model(self, tau: float, J_hat: float, a: float = 0.0) -> np.ndarray:
        """``theta = [a1, a2, a3, b1, b2, b3]`` (eq. 18 for ``a = 0``, :func:`damped_arma`)."""
        ac, b = damped_arma(J_hat, tau, a, self.Ts)
        return np.concatenate((ac, b))

    def reset(self, theta=None) -> None:
        """Restart from the prior (``theta`` is accepted for the RLS interface and ignored)."""
        G = self._x.size
        self._tau, self._J, self._damp = self._tau0, self._J0, 0.0
        self._theta = self.model(self._tau, self._J)
        self._s = np.zeros((3, G))          # s(k-1), s(k-2), s(k-3) per grid point
        self._ym: list[float] | None = None  # [y_m(k), y_m(k-1)]
        self._fy = np.zeros((2, G))         # F y(k), F y(k-1) per grid point (d differs)
        self._Syy, self._Sy = np.zeros(G), np.zeros(G)
        self._S1 = 0.0
        self._Syu, self._Suu, self._Su = np.zeros(G), np.zeros(G), np.zeros(G)
        self._P = np.eye(2) * self.P0
        self._i = 0
        self.at_bound = False
        self.grid_index = -1                # j * nx + i of the last estimate's grid minimum
        self.prediction_error = 0.0
        self.n_updates = 0
        self.V = np.full(G, np.nan)

    # ------------------------------------------------------------------ update
    def update(self, phi, y_next: float, z=None) -> np.ndarray:
        """Add the pair ``(phi(k), y(k+1))`` (eq. 14's regressor) and re-estimate.

        Parameters
        ----------
        phi : ndarray, shape (6,)
            ``[-y(k), -y(k-1), -y(k-2), u(k), u(k-1), u(k-2)]``.
        y_next : float
            ``y(k+1)`` [counts].
        z : ignored
        """
        y = float(y_next)
        u = float(phi[3])
        self.prediction_error = y - float(self._theta @ phi)
        if self._ym is None:                # no pre-windowing: the past equals the first reading
            y0 = -float(phi[0])
            self._ym = [y0, y0]
        y1, y2 = self._ym
        self._ym = [y, y1]
        f = self.f
        fyp = self._fy
        # (1 - q^-1)(1 - d q^-1) y_m = (y - y1) - d (y1 - y2), then 1 / F
        fy = 2.0 * f * fyp[0] - f * f * fyp[1] + ((y - y1) - self._dg * (y1 - y2))
        fyp[1] = fyp[0]
        fyp[0] = fy
        s, c = self._s, self._c
        snew = c[0] * s[0] + c[1] * s[1] + c[2] * s[2] + u            # s(k)
        fu = self._beta[0] * snew + self._beta[1] * s[0] + self._beta[2] * s[1]   # F u(k+1)
        s[2] = s[1]
        s[1] = s[0]
        s[0] = snew
        self._i += 1
        self.n_updates += 1
        if self._i <= self.warmup:
            return self._theta
        lam = self.forgetting
        self._S1 = lam * self._S1 + 1.0
        for acc, v in ((self._Syy, fy * fy), (self._Sy, fy), (self._Syu, fy * fu),
                       (self._Suu, fu * fu), (self._Su, fu)):
            acc *= lam
            acc += v
        if self._S1 >= self.min_samples:
            self._estimate()
        return self._theta

    def _estimate(self) -> None:
        S1 = self._S1
        syy = self._Syy - self._Sy * self._Sy / S1
        syu = self._Syu - self._Sy * self._Su / S1
        suu = self._Suu - self._Su * self._Su / S1
        with np.errstate(divide="ignore", invalid="ignore"):
            g = syu / suu
            V = syy - syu * g
        V = np.where((suu > 0) & (g > 0), V, np.inf)
        k = int(np.argmin(V))
        if not math.isfinite(V[k]):
            return
        self.V = V
        self.grid_index = k
        nx, na = self._xs.size, self._as.size
        j, i = divmod(k, nx)
        # a = 0 (the grid's start) is section 5's model, a physical bound, not a search bound
        self.at_bound = i == 0 or i == nx - 1 or (na > 1 and j == na - 1)
        Vm, gm = V.reshape(na, nx), g.reshape(na, nx)
        xs, dxi, curv = _refine(self._xs, Vm[j], i)
        as_, dai, _ = _refine(self._as, Vm[:, i], j) if na > 1 else (0.0, 0.0, math.nan)
        # g at the refined point: linear in each direction from the grid minimum
        gs = gm[j, i]
        if dxi:
            gs += (gm[j, i + (1 if dxi > 0 else -1)] - gm[j, i]) * abs(dxi)
        if dai:
            gs += (gm[j + (1 if dai > 0 else -1), i] - gm[j, i]) * abs(dai)
        if not gs > 0:
            gs = gm[j, i]
        tau = math.exp(xs)
        self._tau, self._J, self._damp = tau, 1.0 / gs, float(as_)
        self._theta = self.model(tau, self._J, self._damp)
        # relative covariance of (ln tau, ln J_hat): sigma^2 (S^T S)^-1 with the residual variance
        sig2 = max(V[k], 0.0) / S1
        var_x = 2.0 * sig2 / curv if curv > 0 else self.P0
        var_g = sig2 / (suu[k] * gs * gs) if suu[k] > 0 else self.P0
        self._P = np.diag([var_x, var_g])

    # ------------------------------------------------------------------ results
    @property
    def theta(self) -> np.ndarray:
        """Current ``[a1, a2, a3, b1, b2, b3]`` on the structured model."""
        return self._theta

    @property
    def tau(self) -> float:
        """Estimated pressure-loop time constant [s]."""
        return self._tau

    @property
    def J_hat(self) -> float:
        """Estimated inertia [V s^2 / count]."""
        return self._J

    @property
    def damping_rate(self) -> float:
        """Estimated ``a`` [1/s] (0 without ``damping``)."""
        return self._damp

    @property
    def P(self) -> np.ndarray:
        """Approximate covariance of ``(ln tau, ln J_hat)`` (relative variances; ``P0 I`` before
        data)."""
        return self._P

    @property
    def trace(self) -> float:
        """``trace(P)``: the sum of the squared relative standard errors of ``tau`` and ``J_hat``."""
        return float(self._P[0, 0] + self._P[1, 1])

    @property
    def trace_limit(self) -> float:
        """``trace(P)`` above which the estimate is not determined by the data: the prior's."""
        return 2.0 * self.P0


def _refine(x, V, i):
    """Parabolic refinement of the grid minimum ``i`` of ``V(x)`` (``x`` possibly non-uniform):
    ``(x*, signed fraction of the step moved, d2V/dx2)``, the move clipped to half a step."""
    n = x.size
    if not (0 < i < n - 1) or not (math.isfinite(V[i - 1]) and math.isfinite(V[i + 1])):
        return float(x[i]), 0.0, math.nan
    h0, h1 = x[i] - x[i - 1], x[i + 1] - x[i]
    d0, d1 = (V[i] - V[i - 1]) / h0, (V[i + 1] - V[i]) / h1
    d2 = 2.0 * (d1 - d0) / (h0 + h1)
    if not d2 > 0:
        return float(x[i]), 0.0, math.nan
    slope = (d0 * h1 + d1 * h0) / (h0 + h1)      # slope at x[i] of the parabola through the 3
    dx = max(-0.5 * h0, min(0.5 * h1, -slope / d2))
    return float(x[i] + dx), dx / (h1 if dx > 0 else h0), float(d2)
