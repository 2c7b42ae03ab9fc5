"""Recursive instrumental variables with instruments from the reference (closed-loop IV).

In closed loop the encoder noise ``w`` reaches both the output lags and, through the feedback,
the input lags of eq. 14's regressor, so least squares (and BCLS, :mod:`controller.bcls`) is
biased. An instrument vector ``zeta(k)`` that is correlated with ``phi(k)`` but not with the
noise gives the consistent estimate ``theta = (sum zeta phi^T)^-1 sum zeta y``. In closed loop
the reference ``y_d`` is such a signal (Söderström, Stoica & Trulsson, "Instrumental variable
methods for closed-loop systems", Automatica 23, 1987; Söderström & Stoica, *System
Identification*, Prentice Hall 1989, sec. 8.2 and 10.5; Gilson & Van den Hof, "Instrumental
variable methods for closed-loop system identification", Automatica 41, 2005). Here

    zeta(k) = [y_d(k) - y_d(k-1), .., y_d(k-2n+1) - y_d(k-2n)]

(``2n`` differenced reference lags: differencing removes the set-point, which the ARX model has
no constant term for). The recursion with forgetting is the recursive IV of Ljung & Söderström,
*Theory and Practice of Recursive Identification*, MIT Press 1983, sec. 3.5::

    e = y(k+1) - theta^T phi(k)
    K = P zeta / (lambda + phi^T P zeta)
    theta <- theta + K e
    P <- (P - K phi^T P) / lambda

Consistency needs ``sum zeta phi^T`` to be nonsingular, i.e. the reference persistently exciting
of order ``2n``: a single sine (the paper's Fig. 6-7 excitation) is exciting of order 2 only and
leaves ``2n - 2`` directions unidentified (they drift with ``P``); a multisine or a random
reference is needed for the full ARX model. :class:`~controller.structured.StructuredEstimator`
with ``method="iv"`` needs order 2 only.
"""
from __future__ import annotations

import math

import numpy as np

from .arma import check_order
from .estimate import EstimateViews

__all__ = ["RecursiveIV"]


class RecursiveIV(EstimateViews):
    """Recursive IV estimate of ``theta = [a1..an, b1..bn]`` with reference instruments.

    Parameters
    ----------
    n : int
        Model order.
    forgetting : float, default 0.98
        ``lambda``.
    P0 : float, default 1e4
        ``P(0) = P0 I``.
    theta0 : array_like, optional
        Initial estimate.
    cov_max : float, optional
        Bound on ``|trace(P)|`` (rescaling, as in :class:`~controller.rls.RLS`) against the wind-up
        of unexcited directions.
    """

    def __init__(self, n: int, forgetting: float = 0.98, P0: float = 1e4, theta0=None,
                 cov_max: float | None = 1e6):
        self.n = check_order(n)
        lam = float(forgetting)
        if not (0.0 < lam <= 1.0):
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
        if not (math.isfinite(float(P0)) and float(P0) > 0):
            raise ValueError(f"P0 must be a finite number > 0, got {P0!r}")
        self.forgetting, self.P0 = lam, float(P0)
        self.cov_max = None if cov_max is None else float(cov_max)
        m = 2 * self.n
        self.reference_lags = m + 1
        self._theta0 = np.zeros(m) if theta0 is None else np.asarray(theta0, float).ravel().copy()
        if self._theta0.size != m:
            raise ValueError(f"theta0 must have 2n = {m} entries")
        self.reset()

    def reset(self, theta=None) -> None:
        """Restart: ``P = P0 I``, ``theta = theta`` (default ``theta0``)."""
        self._theta = (self._theta0 if theta is None else np.asarray(theta, float).ravel()).copy()
        self._P = np.eye(2 * self.n) * self.P0
        self.prediction_error = 0.0
        self.n_updates = 0
        self.n_skipped = 0

    def update(self, phi, y_next: float, z=None) -> np.ndarray:
        """One recursive-IV step; ``z = [y_d(k), y_d(k-1), ..]`` (``2n + 1`` samples)."""
        if z is None:
            raise ValueError("RecursiveIV needs the reference samples z = [y_d(k), y_d(k-1), ..]")
        m = 2 * self.n
        zz = np.asarray(z, dtype=float)
        zeta = zz[:m] - zz[1:m + 1]
        phi = np.asarray(phi, dtype=float)
        e = float(y_next) - float(self._theta @ phi)
        self.prediction_error = e
        P = self._P
        Pz = P @ zeta
        phiP = phi @ P
        d = self.forgetting + float(phi @ Pz)
        if not (abs(d) > 1e-12 and math.isfinite(d)):
            self.n_skipped += 1
            return self._theta
        self._theta = self._theta + Pz * (e / d)
        P = (P - np.multiply.outer(Pz, phiP) / d) / self.forgetting
        if self.cov_max is not None:
            tr = abs(float(np.trace(P)))
            if tr > self.cov_max:
                P *= self.cov_max / tr
        self._P = P
        self.n_updates += 1
        return self._theta
