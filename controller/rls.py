"""Recursive least squares with constant forgetting, eq. 16-17.

Minimises the exponentially weighted cost of eq. 15,
``J_N = sum_k lambda^(N-k) (y(k) - theta^T phi(k-1))^2``.
"""
from __future__ import annotations

import math

import numpy as np

from . import kernels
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
    state : cffi ``pn_rls *``, optional
        The C state to estimate in (default: a new one). The adaptive controller passes the one
        inside its context (``ffi.addressof(ctx, "rls")``) and the context as ``owner``.
    owner : object, optional
        Kept alive with the estimator (the struct ``state`` points into).

    Notes
    -----
    The update runs in the compiled core (``pn_rls_update``, controller/c/controller_core.c; its
    numpy oracle is :func:`controller.reference.rls_update_reference`); ``theta``, ``P`` and the
    counters are views of the C state. ``P`` is kept exactly symmetric (the rank-one term is formed
    symmetrically), which stops round-off from making it indefinite. Orders up to ``PN_MAXN = 8``.
    """

    def __init__(self, n: int, forgetting: float = 0.98, P0: float = 1e4, theta0=None,
                 dead_zone: float = 0.0, cov_max: float | None = None,
                 reset_trace_min: float | None = None, *, state=None, owner=None):
        ffi, lib = kernels.load()
        self.n = check_order(n, "n", lib.PN_MAXN)  # the compiled core's fixed maximum order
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
        self._ffi, self._lib, self._update_fn = ffi, lib, lib.pn_rls_update
        self._owner = owner
        self._state = ffi.new("pn_rls *") if state is None else state
        if lib.pn_rls_init(self._state, self.n, lam, P0, ffi.NULL, dz, self.cov_max or 0.0,
                           self.reset_trace_min or 0.0) != 0:
            raise ValueError(f"RLS settings out of range: n={n}, forgetting={lam}, P0={P0}, dead_zone={dz}")
        # Z = [P; theta^T] (2n+1 x 2n) lives in the C state; these are views of it
        self._Z = kernels.doubles(ffi, self._state.Z, (m + 1) * m).reshape(m + 1, m)
        self._P = self._Z[:m]
        self._theta = self._Z[m]
        self._phi_obj = None
        self._phi_arg = None
        self.reset()

    def reset(self, theta=None) -> None:
        """Restart: ``P = P0 I``, ``theta = theta`` (default ``theta0``), the counters and the
        prediction error zero."""
        th = self._theta0 if theta is None else np.asarray(theta, dtype=float).ravel()
        if th.size != 2 * self.n:
            raise ValueError(f"theta must have 2n = {2 * self.n} entries, got {th.size}")
        self._lib.pn_rls_reset(self._state, kernels.array_arg(self._ffi, th))

    def update(self, phi, y_next: float) -> np.ndarray:
        """One step of eq. 16-17 with the regressor ``phi(k)`` and the new output ``y(k+1)``.

        With ``e = y(k+1) - theta^T phi`` and ``d = lambda + phi^T P phi``:

        * eq. 16: ``theta <- theta + P phi e / d``
        * eq. 17: ``P <- (P - (P phi)(P phi)^T / d) / lambda``

        Both are one rank-one update of ``Z = [P; theta^T]``,
        ``Z <- D (Z - [P phi; -e] (P phi)^T / d)`` with ``D = diag(1/lambda, .., 1/lambda, 1)``
        (``pn_rls_update`` in controller/c/controller_core.c). The outer product
        ``(P phi)_i (P phi)_j`` is computed before the scaling by ``1/d``, so it is exactly
        symmetric and ``P`` stays exactly symmetric without a symmetrisation pass.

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
        if phi is not self._phi_obj:
            # a float64 array of the right size is passed by reference (and remembered: the
            # controllers pass the same regressor buffer every sample); anything else is copied
            ok = (isinstance(phi, np.ndarray) and phi.dtype == np.float64 and phi.flags.c_contiguous
                  and phi.size == 2 * self.n)
            arr = phi if ok else np.ascontiguousarray(phi, dtype=np.float64).reshape(-1)
            if arr.size != 2 * self.n:
                raise ValueError(f"phi must have 2n = {2 * self.n} entries, got {arr.size}")
            arg = self._ffi.from_buffer("double[]", arr)
            if not ok:
                self._update_fn(self._state, arg, y_next)
                return self._theta
            self._phi_obj, self._phi_arg = phi, arg
        self._update_fn(self._state, self._phi_arg, y_next)
        return self._theta

    @property
    def prediction_error(self) -> float:
        """A-priori prediction error ``e = y(k+1) - theta^T phi(k)`` of the last update [counts]."""
        return self._state.e

    @property
    def n_updates(self) -> int:
        """Updates done since the last reset."""
        return self._state.n_updates

    @property
    def n_skipped(self) -> int:
        """Updates skipped in the dead zone since the last reset."""
        return self._state.n_skipped

    @property
    def n_resets(self) -> int:
        """Covariance resets (``reset_trace_min``) since the last reset."""
        return self._state.n_resets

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
        self._state.lam = lam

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
        self._state.dead_zone = dz
