"""Recursive least squares with constant forgetting, eq. 16-17.

Minimises the exponentially weighted cost of eq. 15,
``J_N = sum_k lambda^(N-k) (y(k) - theta^T phi(k-1))^2``.
"""
from __future__ import annotations

import ctypes
import math

import numpy as np

from .arma import check_order
from .estimate import EstimateViews

__all__ = ["RLS"]


class RLS(EstimateViews):
    """Recursive least-squares estimator of ``theta = [a1..an, b1..bn]`` (eq. 14, 16, 17).

    Parameters
    ----------
    n : int
        Model order; ``theta`` has ``2n`` entries.
    forgetting : float, default 0.98
        Constant forgetting factor ``lambda`` in ``(0, 1]``; the paper used 0.95 .. 0.99.
    P0 : float, default 1e4
        Initial covariance ``P(0) = P0 * I``, ``> 0``. With ``lambda < 1`` its influence decays
        as ``lambda^k``; with ``lambda = 1`` it acts as a ridge prior ``|theta - theta0|^2 / P0``.
    theta0 : array_like, optional
        Initial estimate (default zeros).
    dead_zone : float, default 0.0
        Skip the update (theta and P unchanged) when the a-priori prediction error satisfies
        ``|e| < dead_zone`` [counts]. Sizing it as ``k * q / sqrt(12)`` with ``q = 1`` count (the
        standard deviation of truncation noise) and ``k`` of 2 .. 4 is the standard safeguard
        against fitting quantisation noise and against covariance wind-up.
    cov_max : float, optional
        Bound on ``trace(P)``. Without excitation, forgetting makes ``P`` grow as ``lambda^-k``
        (wind-up); when the trace exceeds ``cov_max``, ``P`` is rescaled to trace ``cov_max``.
    reset_trace_min : float, optional
        Covariance resetting: when ``trace(P)`` falls below this value, ``P`` is reset to
        ``P0 * I`` so that the estimator stays alert (useful with ``lambda = 1``).

    Notes
    -----
    ``P`` is kept exactly symmetric (the rank-one term is formed symmetrically), which stops
    round-off from making it indefinite. The update is written with preallocated buffers and
    six numpy calls because it runs every 91 Hz sample (per-call overhead dominates at 2n <= 8).
    """

    def __init__(self, n: int, forgetting: float = 0.98, P0: float = 1e4, theta0=None,
                 dead_zone: float = 0.0, cov_max: float | None = None,
                 reset_trace_min: float | None = None):
        self.n = check_order(n)
        lam = float(forgetting)
        if not (0.0 < lam <= 1.0):
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
        self._lam = lam
        P0 = float(P0)
        if not (math.isfinite(P0) and P0 > 0):
            raise ValueError(f"P0 must be a finite number > 0, got {P0!r}")
        self.P0 = P0
        dz = float(dead_zone)
        if not (math.isfinite(dz) and dz >= 0):
            raise ValueError(f"dead_zone must be >= 0 [counts], got {dead_zone!r}")
        self._dz = dz
        if cov_max is not None and not (float(cov_max) > 0):
            raise ValueError(f"cov_max must be > 0 or None, got {cov_max!r}")
        self.cov_max = None if cov_max is None else float(cov_max)
        if reset_trace_min is not None and not (float(reset_trace_min) > 0):
            raise ValueError(f"reset_trace_min must be > 0 or None, got {reset_trace_min!r}")
        self.reset_trace_min = None if reset_trace_min is None else float(reset_trace_min)
        m = 2 * self.n
        if theta0 is None:
            self._theta0 = np.zeros(m)
        else:
            t0 = np.asarray(theta0, dtype=float).ravel()
            if t0.size != m or not np.all(np.isfinite(t0)):
                raise ValueError(f"theta0 must have 2n = {m} finite entries, got {t0.size}")
            self._theta0 = t0.copy()
        # Z = [P; theta^T] (2n+1 x 2n): one matvec Z @ phi gives P phi and theta^T phi, and one
        # rank-one update of Z gives eq. 17 and eq. 16 together (see update()).
        self._Z = np.empty((m + 1, m))
        self._P = self._Z[:m]
        self._theta = self._Z[m]
        self._g = np.empty(m + 1)           # [P phi; theta^T phi], then [P phi; -e]
        self._Pphi = self._g[:m]
        self._outer = np.empty((m + 1, m))
        self._kernel_setup()
        self.reset()

    def _kernel_setup(self) -> None:
        """Bind the compiled update (controller/c/kernels.c) to this estimator's buffers."""
        from . import kernels

        lib = kernels.load()
        self._kfn = None
        if lib is None:
            return
        ctx = kernels.RlsCtx(m=2 * self.n, Z=self._Z.ctypes.data, g=self._g.ctypes.data, lam=self.forgetting,
                             dead_zone=self.dead_zone, cov_max=self.cov_max or 0.0,
                             reset_min=self.reset_trace_min or 0.0, P0=self.P0)
        self._ctx = ctx
        self._ctx_addr = ctypes.addressof(ctx)
        self._kfn = lib.pneumo_rls_update
        self._phi_obj = None
        self._phi_addr = 0

    def reset(self, theta=None) -> None:
        """Restart: ``P = P0 I`` and ``theta = theta`` (default ``theta0``)."""
        self._theta[:] = self._theta0 if theta is None else np.asarray(theta, float).ravel()
        self._P[...] = 0.0
        self._P.flat[:: 2 * self.n + 1] = self.P0
        self.prediction_error = 0.0
        self.n_updates = 0
        self.n_skipped = 0
        self.n_resets = 0
        if self._kfn is not None:
            self._ctx.e = 0.0

    def update(self, phi, y_next: float) -> np.ndarray:
        """One step of eq. 16-17 with the regressor ``phi(k)`` and the new output ``y(k+1)``.

        With ``e = y(k+1) - theta^T phi`` and ``d = lambda + phi^T P phi``:

        * eq. 16: ``theta <- theta + P phi e / d``
        * eq. 17: ``P <- (P - (P phi)(P phi)^T / d) / lambda``

        Both are one rank-one update of ``Z = [P; theta^T]``,
        ``Z <- D (Z - [P phi; -e] (P phi)^T / d)`` with ``D = diag(1/lambda, .., 1/lambda, 1)``.
        The outer product ``(P phi)_i (P phi)_j`` is computed before the scaling by ``1/d``, so
        it is exactly symmetric and ``P`` stays exactly symmetric without a symmetrisation pass.

        Parameters
        ----------
        phi : ndarray, shape (2n,)
            Regressor of eq. 14 (``-y`` in counts, ``u`` in volts).
        y_next : float
            Measured ``y(k+1)`` [counts].

        Returns
        -------
        theta : ndarray
            Updated estimate (internal buffer; copy to keep).
        """
        kfn = self._kfn
        if kfn is not None:
            if phi is not self._phi_obj:
                if not (isinstance(phi, np.ndarray) and phi.dtype == np.float64 and phi.flags.c_contiguous
                        and phi.size == 2 * self.n):
                    phi = np.ascontiguousarray(phi, dtype=float).reshape(2 * self.n)
                self._phi_obj = phi
                self._phi_addr = phi.ctypes.data
            kfn(self._ctx_addr, self._phi_addr, y_next)
            return self._theta
        return self._update_py(phi, y_next)

    def _update_py(self, phi, y_next: float) -> np.ndarray:
        """The update in numpy: the reference of the compiled kernel (same operations)."""
        Z, g = self._Z, self._g
        np.dot(Z, phi, out=g)
        m = 2 * self.n
        e = float(y_next) - float(g[m])
        self.prediction_error = e
        if abs(e) < self.dead_zone:
            self.n_skipped += 1
            return self._theta
        lam = self.forgetting
        Pphi = self._Pphi
        denom = lam + float(phi @ Pphi)
        g[m] = -e
        outer = np.multiply.outer(g, Pphi, out=self._outer)
        outer *= 1.0 / denom
        Z -= outer
        if lam != 1.0:
            self._P *= 1.0 / lam
        self.n_updates += 1
        if self.cov_max is not None or self.reset_trace_min is not None:
            P = self._P
            tr = float(np.trace(P))
            if self.cov_max is not None and tr > self.cov_max:
                P *= self.cov_max / tr
            elif self.reset_trace_min is not None and tr < self.reset_trace_min:
                P[...] = 0.0
                P.flat[:: 2 * self.n + 1] = self.P0
                self.n_resets += 1
        return self._theta

    # with the compiled kernel the counters and the last prediction error live in its context
    # (also when the adaptive controller's fused step updates the estimator)
    def _get(name):
        def get(self):
            ctx = self.__dict__.get("_ctx")
            return getattr(ctx, name) if ctx is not None else self.__dict__.get(f"_{name}", 0)

        def set_(self, v):
            ctx = self.__dict__.get("_ctx")
            if ctx is not None:
                setattr(ctx, name, v)
            else:
                self.__dict__[f"_{name}"] = v

        return property(get, set_)

    n_updates = _get("n_updates")
    n_skipped = _get("n_skipped")
    n_resets = _get("n_resets")
    prediction_error = _get("e")
    del _get

    @property
    def forgetting(self) -> float:
        """Forgetting factor ``lambda`` (may be changed between updates)."""
        return self._lam

    @forgetting.setter
    def forgetting(self, lam: float) -> None:
        lam = float(lam)
        if not (0.0 < lam <= 1.0):
            raise ValueError(f"forgetting must be in (0, 1], got {lam!r}")
        self._lam = lam
        if self._kfn is not None:
            self._ctx.lam = lam

    @property
    def dead_zone(self) -> float:
        """RLS dead zone [counts] (may be changed between updates)."""
        return self._dz

    @dead_zone.setter
    def dead_zone(self, dz: float) -> None:
        dz = float(dz)
        if not (math.isfinite(dz) and dz >= 0):
            raise ValueError(f"dead_zone must be >= 0 [counts], got {dz!r}")
        self._dz = dz
        if self._kfn is not None:
            self._ctx.dead_zone = dz
