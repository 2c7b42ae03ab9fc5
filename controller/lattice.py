"""Order- and time-recursive least squares for the ARX model (section 5, Fig. 5).

The paper used a least-squares lattice (Jabbari & Gibson, 1988) to obtain, at every sample, the
minimum of the cost of eq. 15 for all model orders at once. This module computes *exactly the
same quantities* with a different (but equivalent) order-recursive algorithm: a square-root
information (QR) update by Givens rotations of the joint regressor, ordered so that the first
``2m`` columns are the order-``m`` regressor::

    z(k) = [y(k-1), u(k-1), y(k-2), u(k-2), ..., y(k-N), u(k-N) | y(k)]

If ``R`` is the triangular factor of the weighted data matrix (``R^T R = sum lambda^(k-i) z z^T``),
the Gram-Schmidt structure of QR gives the order-``m`` residual sum directly from the last column,
``J_m(k) = sum_{i >= 2m} R[i, 2N]^2``: the order recursion is the lattice's, the time recursion is
one rotation sweep (O(N^2) per sample). Unlike the fast a-posteriori LSL (Diniz, Alg. 7.1), it does
not exploit the shift structure (O(N) per sample), which does not matter offline at 91 Hz.

Windowing: *pre-windowed* — inputs and outputs before the first sample are zero, and every sample
from the first one contributes its equation error (eq. 15 with ``phi(k) = 0`` for ``k < 0``).
"""
from __future__ import annotations

import math

import numpy as np

from .arma import check_order

__all__ = ["LatticeFilter"]


class LatticeFilter:
    """Exact least-squares performance index ``J_m(k)`` of eq. 15 for orders ``0 .. n_max``.

    Parameters
    ----------
    n_max : int
        Highest model order (order ``m`` = ``m`` output lags and ``m`` input lags, eq. 14).
    forgetting : float, default 1.0
        Exponential weight ``lambda`` in ``(0, 1]``.

    Notes
    -----
    ``J[0]`` is the weighted energy of ``y`` (no model). The values equal the batch weighted
    least-squares residual sums, pre-windowed, at every sample once the data are persistently
    exciting (``k >= 2 n_max + 1``); during start-up rank-deficient columns are handled exactly
    when they are identically zero (pre-windowing) and otherwise to round-off.
    """

    def __init__(self, n_max: int, forgetting: float = 1.0):
        self.n_max = check_order(n_max, "n_max")
        lam = float(forgetting)
        if not (0.0 < lam <= 1.0):
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
        self.forgetting = lam
        self._sqrt_lam = math.sqrt(lam)
        self.reset()

    def reset(self) -> None:
        """Forget all data."""
        N = self.n_max
        self._m = 2 * N + 1
        self._R = np.zeros((self._m, self._m))
        self._past = np.zeros(2 * N)   # [y(k-1), u(k-1), y(k-2), u(k-2), ...]
        self._z = np.zeros(self._m)
        self.n_samples = 0

    def update(self, u: float, y: float) -> np.ndarray:
        """Add the sample ``(u(k) [V], y(k) [counts])`` and return :attr:`J`.

        ``y(k)`` is predicted from the past only (``u(k)`` enters the regressor of ``y(k+1)``).
        """
        u, y = float(u), float(y)
        if not (math.isfinite(u) and math.isfinite(y)):
            raise ValueError(f"u and y must be finite, got u={u!r}, y={y!r}")
        R, z, m = self._R, self._z, self._m
        z[:-1] = self._past
        z[-1] = y
        if self._sqrt_lam != 1.0:
            R *= self._sqrt_lam
        for i in range(m):
            zi = z[i]
            if zi == 0.0:
                continue
            rii = R[i, i]
            r = math.hypot(rii, zi)
            c, s = rii / r, zi / r
            Ri = R[i, i:].copy()
            zt = z[i:]
            R[i, i:] = c * Ri + s * zt
            z[i:] = c * zt - s * Ri
        p = self._past
        p[2:] = p[:-2]
        p[0], p[1] = y, u
        self.n_samples += 1
        return self.J

    @property
    def J(self) -> np.ndarray:
        """``[J_0, J_1, .., J_nmax]`` at the current time (minimum of eq. 15 per order)."""
        col2 = self._R[:, -1] ** 2
        tail = np.cumsum(col2[::-1])[::-1]        # tail[i] = sum_{j >= i} col2[j]
        return tail[0::2].copy()

    def theta(self, order: int) -> np.ndarray:
        """Least-squares ``[a1..am, b1..bm]`` (eq. 14) of order ``m = order``."""
        m = check_order(order, "order", self.n_max)
        k = 2 * m
        Rm = self._R[:k, :k]
        if np.any(np.abs(np.diag(Rm)) <= 1e-300):
            raise ValueError(f"not enough exciting data yet for order {m}")
        x = np.linalg.solve(np.triu(Rm), self._R[:k, -1])
        return np.concatenate((-x[0::2], x[1::2]))
