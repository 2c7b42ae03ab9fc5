"""Estimator of section 5's structured third-order model (J_hat and tau only, eq. 18).

The reduced plant of section 5 is ``counts'' = v / J_hat`` behind the pressure loop
``1/(tau s + 1)``; with a zero-order hold (eq. 18, :func:`~controller.arma.reduced_arma`)::

    A(q^-1) = (1 - q^-1)^2 (1 - p q^-1),   p = exp(-T / tau)
            -> a = [-2 - p, 1 + 2 p, -p]
    B(q^-1) = g (beta1(p) q^-1 + beta2(p) q^-2 + beta3(p) q^-3),   g = 1 / J_hat

where ``beta_i(p)`` are eq. 18's ``b_i`` for ``J_hat = 1``. Instead of the ``2n = 6`` free
coefficients of eq. 14 only ``(p, g)`` are estimated: the double integrator (``A(1) = 0`` and the
double root at 1) and the ZOH zeros are imposed by the physics. The 6-vector
``theta(p, g) = alpha(p) + g gamma(p)`` (``alpha = [a(p); 0]``, ``gamma = [0; beta(p)]``) is what
the adaptive controller sees, so the estimator is a drop-in for :class:`~controller.rls.RLS`.

Criteria (all computed from exponentially weighted sufficient statistics, forgetting
``lambda`` as in eq. 15; ``g`` is eliminated in closed form for each ``p`` - variable projection,
Golub & Pereyra, SIAM J. Numer. Anal. 10, 1973 - and ``p`` is found by a bounded 1-D search):

``method="ls"``
    Structured least squares: minimise eq. 15's ``V = sum lambda^(N-k) (y(k+1) - theta^T phi(k))^2``
    over ``(p, g)`` only.
``method="bcls"``
    Bias-compensated structured LS: with output quantisation noise ``w`` (white, variance
    ``sigma^2 = 1/12`` count^2 for 1-count truncation or rounding; Widrow & Kollar, *Quantization
    Noise*, 2008) the equation error of the true parameters is ``A(q^-1) w`` and
    ``E[V] = V_0 + s sigma^2 (1 + a1^2 + a2^2 + a3^2)`` (``s = sum lambda^(N-k)``) when ``w`` is
    uncorrelated with the regressor (open loop). Minimising ``V - s sigma^2 |[1, a(p)]|^2``
    removes that term, the bias-compensation principle of Sagara & Wada (IJC 25, 1977) and
    Stoica & Söderström (IJC 35, 1982) applied to the structured model. The truncation mean 1/2
    drops out exactly because ``A(1) = 0``. In closed loop ``w`` reaches ``u`` through the
    feedback, so the compensation is then only approximate (see :mod:`controller.bcls`).
``method="iv"``
    Extended instrumental variables (Söderström & Stoica, *System Identification*, 1989,
    ch. 8; closed-loop IV with instruments from the reference, Söderström, Stoica & Trulsson,
    Automatica 23, 1987; Gilson & Van den Hof, Automatica 41, 2005): minimise
    ``|sum lambda^(N-k) zeta(k) (y(k+1) - theta(p, g)^T phi(k))|^2`` with the instruments
    ``zeta(k) = [y_d(k-j) - y_d(k-j-1)]_{j=0..m-1}`` (differenced reference, no DC). ``y_d`` is
    independent of the encoder noise, so the estimate is consistent in closed loop; two
    parameters need the reference to be persistently exciting of order 2 only - one sine, the
    paper's own excitation, is enough (the 6-parameter IV of :mod:`controller.ivls` needs 6).
"""
from __future__ import annotations

import math

import numpy as np

from common.constants import TS

from .arma import reduced_arma

__all__ = ["StructuredEstimator"]

_GOLD = 0.5 * (3.0 - math.sqrt(5.0))


class StructuredEstimator:
    """Recursive estimator of ``(J_hat, tau)`` of section 5's model, returning eq. 14's theta.

    Parameters
    ----------
    n : int
        Must be 3 (the structured model is third order).
    Ts : float
        Sampling interval [s] (1/91 s).
    forgetting : float, default 0.98
        ``lambda`` of eq. 15, in ``(0, 1]``.
    P0 : float, default 1e4
        Ridge prior ``|theta - theta0|^2 / P0`` that decays as ``lambda^k``, exactly as
        ``P(0) = P0 I`` does in :class:`~controller.rls.RLS` (LS and BCLS methods).
    method : {"bcls", "ls", "iv"}, default "bcls"
        Criterion, see the module notes.
    noise_var : float, default 1/12
        Quantisation-noise variance [count^2] (``q^2 / 12`` with ``q = 1`` count).
    tau0, J0 : float
        Initial guess (before data): ``tau0`` [s] and ``J0`` [V s^2 / count]; ``theta0`` of the
        ridge prior is the model they give.
    tau_bounds : (float, float), default (0.05 Ts, 50 Ts)
        Search interval for ``tau`` [s].
    instruments : int, default 4
        Number ``m`` of differenced-reference instruments (``method="iv"``).
    """

    def __init__(self, n: int = 3, Ts: float = TS, forgetting: float = 0.98,
                 P0: float = 1e4, method: str = "bcls", noise_var: float = 1.0 / 12.0,
                 tau0: float = 0.01, J0: float = 2e-4, tau_bounds=None, instruments: int = 4):
        if n != 3:
            raise ValueError(f"the structured model of section 5 is third order: n must be 3, got {n!r}")
        if method not in ("bcls", "ls", "iv"):
            raise ValueError(f"method must be 'bcls', 'ls' or 'iv', got {method!r}")
        lam = float(forgetting)
        if not (0.0 < lam <= 1.0):
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
        if not (float(P0) > 0 and math.isfinite(P0)):
            raise ValueError(f"P0 must be a finite number > 0, got {P0!r}")
        if not (float(Ts) > 0):
            raise ValueError(f"Ts must be > 0, got {Ts!r}")
        if not (float(noise_var) >= 0):
            raise ValueError(f"noise_var must be >= 0, got {noise_var!r}")
        self.n = 3
        self.Ts = float(Ts)
        self.forgetting = lam
        self.P0 = float(P0)
        self.method = method
        self.noise_var = float(noise_var)
        lo, hi = tau_bounds if tau_bounds is not None else (0.05 * self.Ts, 50.0 * self.Ts)
        if not (0 < lo < hi):
            raise ValueError(f"tau_bounds must satisfy 0 < lo < hi, got {tau_bounds!r}")
        # search in p = exp(-Ts/tau), monotone in tau
        self._p_lo, self._p_hi = math.exp(-self.Ts / lo), math.exp(-self.Ts / hi)
        self.m_instr = int(instruments)
        if method == "iv" and self.m_instr < 2:
            raise ValueError("instruments must be >= 2 for two parameters")
        self.reference_lags = self.m_instr + 1 if method == "iv" else 0
        self._tau0, self._g0 = float(tau0), 1.0 / float(J0)
        self.reset()

    # ------------------------------------------------------------------ model
    def model(self, p: float, g: float) -> np.ndarray:
        """``theta(p, g) = [a1, a2, a3, b1, b2, b3]`` (eq. 18 with ``tau = -Ts / ln p``)."""
        alpha, gamma = self._basis(p)
        return alpha + g * gamma

    def _basis(self, p: float):
        tau = -self.Ts / math.log(p)
        a, beta = reduced_arma(1.0, tau, self.Ts)
        alpha = np.concatenate((a, np.zeros(3)))
        gamma = np.concatenate((np.zeros(3), beta))
        return alpha, gamma

    # ------------------------------------------------------------------ state
    def reset(self, theta=None) -> None:
        """Restart from the prior (``theta`` is accepted for the RLS interface and ignored:
        a general 6-vector need not lie on the structured model)."""
        p0 = math.exp(-self.Ts / self._tau0)
        self._p, self._g = p0, self._g0
        th0 = self.model(p0, self._g0)
        self._theta0 = th0.copy()
        self._theta = th0.copy()
        # Statistics of x(k) = [D2y(k+1), D2y(k), u(k), u(k-1), u(k-2)] (second differences of
        # the integer counts are exact and O(1), so the criterion has no cancellation); the
        # equation error is e = c^T x with c = [1, -p, -g beta(p)].
        if self.method == "iv":
            self._R = np.zeros((self.m_instr, 5))
        else:
            # ridge prior |theta - theta0|^2 / P0 on the b's, decaying as lambda^k
            self._R = np.zeros((5, 5))
            self._R[2:, 2:] = np.eye(3) / self.P0
            self._R[0, 0] = float(th0[3:] @ th0[3:]) / self.P0
            self._R[0, 2:] = self._R[2:, 0] = th0[3:] / self.P0
        self._s = 0.0                 # sum lambda^(N-k): effective number of samples
        self._P = np.eye(2)            # relative variances of (ln tau, ln J_hat) before data
        # the instruments' own correlation: for method "iv" only
        self._Z: np.ndarray | None = np.zeros((self.m_instr, self.m_instr)) if self.method == "iv" else None
        self.prediction_error = 0.0
        self.n_updates = 0
        self.n_skipped = 0

    def _criterion(self, p: float):
        """``(V(p), g(p))`` with ``g`` eliminated in closed form (``V`` up to a constant)."""
        tau = -self.Ts / math.log(p)
        beta = reduced_arma(1.0, tau, self.Ts)[1]
        R = self._R
        c0 = np.array([1.0, -p, 0.0, 0.0, 0.0])
        c1 = np.concatenate(([0.0, 0.0], -beta))     # e = (c0 + g c1)^T x
        if self.method == "iv":
            r0, r1 = R @ c0, R @ c1
            cc = float(r1 @ r1)
            g = -float(r1 @ r0) / cc if cc > 0 else self._g
            if not g > 0.0:
                return math.inf, g           # J_hat > 0: outside the physical model
            v = r0 + g * r1
            return float(v @ v), g
        R0, R1 = R @ c0, R @ c1
        gg = float(c1 @ R1)
        g = -float(c1 @ R0) / gg if gg > 0 else self._g
        if not g > 0.0:
            return math.inf, g               # J_hat > 0: outside the physical model
        V = float(c0 @ R0) + g * float(c1 @ R0)
        if self.method == "bcls":
            a = (-2.0 - p, 1.0 + 2.0 * p, -p)
            V -= self._s * self.noise_var * (1.0 + a[0] ** 2 + a[1] ** 2 + a[2] ** 2)
        return V, g

    def _search(self):
        """Golden-section search of ``V(p)`` on the bounded interval (deterministic, 40 steps,
        preceded by a coarse grid so that the bracket holds the global minimum)."""
        lo, hi = self._p_lo, self._p_hi
        grid = np.linspace(lo, hi, 17)
        vals = [self._criterion(float(x))[0] for x in grid]
        i = int(np.argmin(vals))
        a = float(grid[max(i - 1, 0)])
        b = float(grid[min(i + 1, len(grid) - 1)])
        c = a + _GOLD * (b - a)          # a < c < d < b
        d = b - _GOLD * (b - a)
        fc, fd = self._criterion(c)[0], self._criterion(d)[0]
        for _ in range(30):
            if fc < fd:
                b, d, fd = d, c, fc
                c = a + _GOLD * (b - a)
                fc = self._criterion(c)[0]
            else:
                a, c, fc = c, d, fd
                d = b - _GOLD * (b - a)
                fd = self._criterion(d)[0]
        p = 0.5 * (a + b)
        V, g = self._criterion(p)
        if not math.isfinite(V):             # no p with g > 0: keep the last estimate
            return self._p, self._g
        return p, g

    def update(self, phi, y_next: float, z=None) -> np.ndarray:
        """Add the pair ``(phi(k), y(k+1))`` and re-estimate ``(p, g)``.

        Parameters
        ----------
        phi : ndarray, shape (6,)
            Regressor of eq. 14.
        y_next : float
            ``y(k+1)`` [counts].
        z : sequence of float, optional
            Reference samples ``[y_d(k), y_d(k-1), ..]`` (at least ``reference_lags``), needed by
            ``method="iv"``.
        """
        phi = np.asarray(phi, dtype=float)
        y = float(y_next)
        self.prediction_error = y - float(self._theta @ phi)
        lam = self.forgetting
        # phi = [-y(k), -y(k-1), -y(k-2), u(k), u(k-1), u(k-2)]
        d2_next = y + 2.0 * phi[0] - phi[1]
        d2 = -phi[0] + 2.0 * phi[1] - phi[2]
        x = np.array([d2_next, d2, phi[3], phi[4], phi[5]])
        self._R *= lam
        if self.method == "iv":
            if z is None:
                raise ValueError("method 'iv' needs the reference samples z")
            zz = np.asarray(z, dtype=float)
            zeta = zz[:self.m_instr] - zz[1:self.m_instr + 1]
            self._R += np.multiply.outer(zeta, x)
            Z = self._Z
            assert Z is not None  # method "iv"
            Z *= lam
            Z += np.multiply.outer(zeta, zeta)
        else:
            self._R += np.multiply.outer(x, x)
        self._s = lam * self._s + 1.0
        self.n_updates += 1
        p, g = self._search()
        if math.isfinite(p) and math.isfinite(g):
            self._p, self._g = p, g
            self._theta = self.model(p, g)
        return self._theta

    # ------------------------------------------------------------------ results
    @property
    def theta(self) -> np.ndarray:
        """Current ``[a1, a2, a3, b1, b2, b3]`` on the structured model."""
        return self._theta

    @property
    def tau(self) -> float:
        """Estimated pressure-loop time constant [s]."""
        return -self.Ts / math.log(self._p)

    @property
    def J_hat(self) -> float:
        """Estimated inertia [V s^2 / count] (``1/g``)."""
        return 1.0 / self._g if self._g != 0 else math.inf

    @property
    def P(self) -> np.ndarray:
        """Approximate covariance of ``(ln tau, ln J_hat)`` (relative variances, as
        :class:`~controller.pem.StructuredPEM`'s; the identity before data): ``sigma^2 M^-1``
        with ``M = S^T R S`` (LS, BCLS; ``S = d c / d(p, g)``, ``c`` the coefficient vector of the
        equation error on ``x``) and the equation-error variance of the quantisation floor
        ``sigma^2 = noise_var (1 + a1^2 + a2^2 + a3^2)``; for IV
        ``sigma^2 (R S)^-1 Z (R S)^-T`` with ``Z = sum lambda^(N-k) zeta zeta^T``, mapped to
        ``(ln tau, ln g)`` by ``d ln tau / dp = -1 / (p ln p)``, ``d ln g / dg = 1 / g``."""
        if self.n_updates == 0:
            return self._P                   # the prior: relative variance 1
        p, g = self._p, self._g
        h = 1e-6
        def c(pp):
            beta = reduced_arma(1.0, -self.Ts / math.log(pp), self.Ts)[1]
            return np.concatenate(([1.0, -pp], -g * beta)), np.concatenate(([0.0, 0.0], -beta))
        S = np.column_stack(((c(min(p + h, 1 - 1e-9))[0] - c(max(p - h, 1e-12))[0]) / (2 * h),
                             c(p)[1]))
        RS = self._R @ S
        a = (-2.0 - p, 1.0 + 2.0 * p, -p)
        sig2 = self.noise_var * (1.0 + a[0] ** 2 + a[1] ** 2 + a[2] ** 2)
        try:
            if self.method == "iv":
                assert self._Z is not None  # method "iv"
                Mi = np.linalg.pinv(RS)
                Pm = sig2 * Mi @ self._Z @ Mi.T
            else:
                Pm = sig2 * np.linalg.inv(S.T @ RS)
        except np.linalg.LinAlgError:
            return np.full((2, 2), math.inf)
        Jac = np.diag([-1.0 / (p * math.log(p)), 1.0 / g])
        Pr = Jac @ Pm @ Jac
        return Pr if np.all(np.isfinite(Pr)) else np.full((2, 2), math.inf)

    @property
    def trace(self) -> float:
        """``trace(P)`` of the structured parameters."""
        return float(np.trace(self.P))

    @property
    def trace_limit(self) -> float:
        """``trace(P)`` above which the estimate is not determined by the data: 2, relative
        standard errors of 100 % on ``tau`` and ``J_hat``."""
        return 2.0

    @property
    def at_bound(self) -> bool:
        """``tau`` within 2 % (in ``ln tau``) of a bound of the search range ``tau_bounds``."""
        lo, hi = -self.Ts / math.log(self._p_lo), -self.Ts / math.log(self._p_hi)
        t = self.tau
        return not (math.log(t / lo) > 0.02 and math.log(hi / t) > 0.02)
