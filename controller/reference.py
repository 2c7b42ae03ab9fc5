"""numpy oracles of the compiled controller core (controller/c/controller_core.c), for the tests.

The run path never calls these: :class:`~controller.rls.RLS`, :class:`~controller.diophantine.
DiophantineSolver` and :class:`~controller.adaptive.AdaptivePolePlacement` run the C code.
tests/test_kernels.py compares the two. Each oracle is written independently of the C code (numpy
matvecs and ``np.linalg``), with the same definitions: the rank-one form of eq. 16-17, the
equilibrated Sylvester matrix of eq. 20 and its exact 1-norm condition number.
"""
from __future__ import annotations

import math

import numpy as np

from .arma import ArmaRegressor
from .compensator import PolynomialCompensator
from .diophantine import CommonFactorError, sylvester_matrix

__all__ = ["rls_update_reference", "diophantine_reference", "AdaptiveReference"]


def rls_update_reference(Z: np.ndarray, phi, y_next: float, forgetting: float, dead_zone: float = 0.0,
                         cov_max: float | None = None, reset_trace_min: float | None = None,
                         P0: float = 1e4) -> tuple[float, str]:
    """One RLS update (eq. 16-17) of ``Z = [P; theta^T]`` (shape ``(2n+1, 2n)``) in place.

    ``Z <- D (Z - [P phi; -e] (P phi)^T / d)`` with ``e = y - theta^T phi``,
    ``d = lambda + phi^T P phi`` and ``D = diag(1/lambda, .., 1/lambda, 1)``; then the bound
    ``cov_max`` on ``trace(P)`` (rescaling) or the reset ``P = P0 I`` below ``reset_trace_min``.

    Parameters
    ----------
    Z : ndarray, shape (2n+1, 2n)
        ``[P; theta^T]``, updated in place.
    phi : array_like, shape (2n,)
        Regressor of eq. 14.
    y_next : float
        ``y(k+1)`` [counts].
    forgetting, dead_zone, cov_max, reset_trace_min, P0
        As for :class:`~controller.rls.RLS`.

    Returns
    -------
    e : float
        A-priori prediction error [counts].
    what : str
        ``"skipped"`` (dead zone), ``"updated"`` or ``"reset"`` (covariance reset).
    """
    m = Z.shape[1]
    phi = np.asarray(phi, dtype=float)
    g = Z @ phi
    e = float(y_next) - float(g[m])
    if abs(e) < dead_zone:
        return e, "skipped"
    Pphi = g[:m].copy()
    denom = forgetting + float(phi @ Pphi)
    g[m] = -e
    Z -= np.multiply.outer(g, Pphi) * (1.0 / denom)
    if forgetting != 1.0:
        Z[:m] *= 1.0 / forgetting
    tr = float(np.trace(Z[:m]))
    if cov_max is not None and tr > cov_max:
        Z[:m] *= cov_max / tr
    elif reset_trace_min is not None and tr < reset_trace_min:
        Z[:m] = np.eye(m) * P0
        return e, "reset"
    return e, "updated"


def diophantine_reference(theta, a_star, cond_max: float = 1e8):
    """Eq. 20 with numpy: ``l``, ``p`` and the exact 1-norm condition number of the equilibrated
    Sylvester matrix (B columns scaled by ``s = (1 + sum|a_i|) / sum|b_i|``).

    Returns
    -------
    l, p : ndarray, shape (n,)
        ``[1, l1..l_{n-1}]`` and ``[p0..p_{n-1}]`` [V/count].
    cond : float
        ``||M||_1 ||M^-1||_1`` of the equilibrated matrix.

    Raises
    ------
    CommonFactorError
        For ``B = 0``, a singular matrix or ``cond > cond_max`` (as the compiled solve).
    """
    th = np.asarray(theta, dtype=float).ravel()
    n = th.size // 2
    a, b = th[:n], th[n:]
    sb = float(np.abs(b).sum())
    if not sb > 0.0 or not math.isfinite(float(np.abs(a).sum()) + sb):
        raise CommonFactorError("B = 0 (or non-finite)")
    s = (1.0 + float(np.abs(a).sum())) / sb
    M = sylvester_matrix(a, s * b)
    try:
        Minv = np.linalg.inv(M)
    except np.linalg.LinAlgError:
        raise CommonFactorError("singular Sylvester matrix") from None
    cond = float(np.abs(M).sum(axis=0).max() * np.abs(Minv).sum(axis=0).max())
    if not cond <= cond_max:
        raise CommonFactorError(f"cond {cond:.3g} > cond_max", cond)
    x = np.linalg.solve(M, np.asarray(a_star, dtype=float))
    return x[:n], s * x[n:], cond


class AdaptiveReference:
    """The adaptive step (section 6) in Python with the two oracles above: the meaning of
    ``pn_adaptive_step`` spelt out (RLS, eq. 20 from the last finite estimate, eq. 12 clipped, the
    lead and 0 V for a non-finite output, the shift of the past).

    Parameters
    ----------
    config : controller.adaptive.AdaptiveConfig
        With ``estimator = "rls"``.
    a_star : ndarray, shape (2n,)
        ``[1, a*1..a*_{2n-1}]``.
    lead_l, lead_p : sequence of float
        The compensator before adaptation (eq. 12).
    """

    def __init__(self, config, a_star, lead_l, lead_p):
        c = self.config = config
        n = self.n = c.n
        self.Z = np.zeros((2 * n + 1, 2 * n))
        self.Z[:2 * n] = np.eye(2 * n) * c.P0
        if c.theta0 is not None:
            self.Z[2 * n] = c.theta0
        self.good = self.Z[2 * n].copy()
        self.a_star = np.asarray(a_star, dtype=float)
        self.lead = (list(lead_l), list(lead_p))
        self.comp = PolynomialCompensator(lead_l, lead_p, history=n, u_limit=c.u_limit)
        self.regressor = ArmaRegressor(n)
        self.k = 0
        self.counts = dict(n_updates=0, n_fallbacks=0, n_nonfinite=0)
        self.last_cond = math.nan

    def step(self, t: float, y: float, y_ref: float) -> float:
        """``u(k)`` [V] for ``y(k)``, ``y_d(k)`` [counts] at ``t`` [s]."""
        c, n, st = self.config, self.n, self.counts
        e = float(y) - float(y_ref)
        if self.k > 0:
            rls_update_reference(self.Z, self.regressor.phi, y, c.forgetting, c.dead_zone, c.cov_max, None, c.P0)
            if np.all(np.isfinite(self.Z[2 * n])):
                self.good = self.Z[2 * n].copy()
            else:
                self.Z[:2 * n] = np.eye(2 * n) * c.P0
                self.Z[2 * n] = self.good
                st["n_nonfinite"] += 1
        if t >= c.switch_time:
            try:
                l, p, self.last_cond = diophantine_reference(self.good, self.a_star, c.cond_max)
                if np.all(np.isfinite(np.r_[l, p])):
                    self.comp.set_coefficients(l, p)
                    st["n_updates"] += 1
                else:
                    st["n_fallbacks"] += 1
            except CommonFactorError as exc:
                self.last_cond = exc.cond
                st["n_fallbacks"] += 1
        u = self.comp.output(e)
        if not math.isfinite(u):
            self.comp.reset()
            self.comp.set_coefficients(*self.lead)
            st["n_nonfinite"] += 1
            u = 0.0
        self.comp.commit(e, u)
        self.regressor.push(y, u)
        self.k += 1
        return u
