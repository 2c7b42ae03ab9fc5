"""Bias-compensated least squares for an ARX model behind a quantising encoder (eq. 14-15).

The encoder reads ``y_m = y + w`` with ``w`` the quantisation error: uniform on ``[0, 1)`` count
for truncation (mean ``mu = 1/2``), on ``[-1/2, 1/2)`` for rounding (``mu = 0``), variance
``sigma^2 = 1/12`` in both cases, and white when the signal crosses many levels (Widrow & Kollar,
*Quantization Noise*, Cambridge 2008, ch. 4-5). With ``phi`` built from ``y_m`` (eq. 14) the
least-squares estimate of eq. 15 is biased: the true parameters leave the equation error
``w(k+1) + a1 w(k) + .. + an w(k-n+1)``, correlated with the ``-y_m`` entries of ``phi``, so

    E[phi(k) (y_m(k+1) - phi(k)^T theta)] = -sigma^2 D theta,   D = diag(1,..,1, 0,..,0)

(``n`` ones for the output lags; ``w`` assumed uncorrelated with ``u``). Hence with the weighted
sums ``R = sum lambda^(N-k) phi phi^T``, ``r = sum lambda^(N-k) phi y_m`` and
``s = sum lambda^(N-k)``::

    theta_BCLS = (R - s sigma^2 D)^-1 r

the bias-compensated (bias-eliminated) least squares of Sagara & Wada (Int. J. Control 25, 1977)
and Stoica & Söderström (Int. J. Control 35, 1982); see Söderström, "Errors-in-variables methods
in system identification", Automatica 43, 2007, sec. 4. The mean is removed first
(``y_m - mu`` in both ``phi`` and ``y``).

Closed loop: ``u(k) = -(P/L)(y_m(k) - y_d(k))`` contains ``w(k), w(k-1), ..``, so the ``u``
entries of ``phi`` are correlated with the equation error as well and the compensation above is
incomplete: BCLS is consistent in open loop only. Besides, in the paper's set-up the output
lags are nearly collinear (the third difference of a 70-count, 1 Hz sine at 91 Hz is 0.02 count,
far below ``sigma = 0.29``), so ``R - s sigma^2 D`` is close to singular and the estimate wanders;
the estimator keeps the last estimate when the corrected matrix is not positive definite.
"""
from __future__ import annotations

import math

import numpy as np

from .arma import check_order
from .estimate import EstimateViews

__all__ = ["BCLS"]


class BCLS(EstimateViews):
    """Recursive bias-compensated least squares of ``theta = [a1..an, b1..bn]``.

    Parameters
    ----------
    n : int
        Model order.
    forgetting : float, default 0.98
        ``lambda`` of eq. 15.
    P0 : float, default 1e4
        Ridge prior ``|theta - theta0|^2 / P0`` decaying as ``lambda^k`` (the ``P(0) = P0 I`` of
        :class:`~controller.rls.RLS`).
    theta0 : array_like, optional
        Prior estimate (zeros).
    noise_var : float, default 1/12
        Quantisation-noise variance ``sigma^2`` [count^2].
    noise_mean : float, default 0.5
        Quantisation-error mean [counts]: 0.5 for truncation, 0 for rounding.

    Notes
    -----
    ``P`` is ``(R - s sigma^2 D)^-1``, the counterpart of RLS's ``P`` (up to the prior).
    """

    reference_lags = 0

    def __init__(self, n: int, forgetting: float = 0.98, P0: float = 1e4, theta0=None,
                 noise_var: float = 1.0 / 12.0, noise_mean: float = 0.5):
        self.n = check_order(n)
        lam = float(forgetting)
        if not (0.0 < lam <= 1.0):
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
        if not (math.isfinite(float(P0)) and float(P0) > 0):
            raise ValueError(f"P0 must be a finite number > 0, got {P0!r}")
        if not (float(noise_var) >= 0):
            raise ValueError(f"noise_var must be >= 0, got {noise_var!r}")
        self.forgetting, self.P0 = lam, float(P0)
        self.noise_var, self.noise_mean = float(noise_var), float(noise_mean)
        m = 2 * self.n
        self._theta0 = np.zeros(m) if theta0 is None else np.asarray(theta0, float).ravel().copy()
        if self._theta0.size != m:
            raise ValueError(f"theta0 must have 2n = {m} entries")
        self._D = np.diag(np.r_[np.ones(self.n), np.zeros(self.n)])
        self.reset()

    def reset(self, theta=None) -> None:
        """Restart from the prior (``theta`` replaces ``theta0`` if given)."""
        th = self._theta0 if theta is None else np.asarray(theta, float).ravel()
        m = 2 * self.n
        self._R = np.eye(m) / self.P0
        self._r = th / self.P0
        self._s = 0.0
        self._theta = th.copy()
        self._P = np.eye(m) * self.P0
        self.prediction_error = 0.0
        self.n_updates = 0
        self.n_skipped = 0

    def update(self, phi, y_next: float, z=None) -> np.ndarray:
        """Add ``(phi(k), y(k+1))`` and return ``(R - s sigma^2 D)^-1 r`` (``z`` unused)."""
        n, mu = self.n, self.noise_mean
        ph = np.array(phi, dtype=float)
        ph[:n] += mu                     # -y_m + mu = -(y_m - mu)
        y = float(y_next) - mu
        self.prediction_error = float(y_next) - float(self._theta @ np.asarray(phi, float))
        lam = self.forgetting
        self._R *= lam
        self._r *= lam
        self._R += np.multiply.outer(ph, ph)
        self._r += ph * y
        self._s = lam * self._s + 1.0
        M = self._R - (self._s * self.noise_var) * self._D
        try:
            L = np.linalg.cholesky(M)
        except np.linalg.LinAlgError:
            self.n_skipped += 1          # corrected matrix not positive definite: keep theta
            return self._theta
        Linv = np.linalg.inv(L)
        self._P = Linv.T @ Linv
        self._theta = self._P @ self._r
        self.n_updates += 1
        return self._theta
