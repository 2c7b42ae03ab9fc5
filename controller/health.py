"""Health of an estimate: at a bound of its search range, a diverging covariance, and the
frozen-time closed loop (the compensator in use against the model it was designed from).

The frozen-time loop of eq. 12-13: with ``A y = B u`` and ``L u = -P e`` (``e = y - y_d``) the
closed loop's characteristic polynomial is ``A L + B P`` (the left side of eq. 19). Pole placement
makes it ``A*`` for the estimate it solved eq. 20 with; it differs (and may be unstable) while the
lead runs, after a fallback (the last good compensator kept) or when the design saturates.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["closed_loop_polynomial", "closed_loop_radius", "at_bound", "trace_limit"]


def closed_loop_polynomial(theta, l, p) -> np.ndarray:
    """Coefficients (in ``q^-1``, from ``q^0``) of ``A L + B P`` for ``theta = [a1..an, b1..bn]``."""
    th = np.asarray(theta, dtype=float).ravel()
    n = th.size // 2
    A = np.r_[1.0, th[:n]]
    B = np.r_[0.0, th[n:]]
    al = np.convolve(A, np.asarray(l, dtype=float).ravel())
    bp = np.convolve(B, np.asarray(p, dtype=float).ravel())
    out = np.zeros(max(al.size, bp.size))
    out[:al.size] += al
    out[:bp.size] += bp
    return out


def closed_loop_radius(theta, l, p) -> float:
    """Largest ``|z|`` of the roots of ``A L + B P`` (``< 1``: the frozen-time loop is stable;
    ``nan`` if the estimate or the compensator is not finite)."""
    c = closed_loop_polynomial(theta, l, p)
    if not np.all(np.isfinite(c)) or c[0] == 0.0:
        return math.nan
    # a polynomial in q^-1 with coefficients c has the z-roots of c read as a polynomial in z
    r = np.roots(np.trim_zeros(c, "b"))
    return float(np.max(np.abs(r))) if r.size else 0.0


def at_bound(estimator) -> bool:
    """``True`` when the estimate sits at (or within 2 % in ``ln tau`` of) a bound of the
    estimator's search range; ``False`` for the unbounded ones (RLS, BCLS, IV)."""
    return bool(getattr(estimator, "at_bound", False))


def trace_limit(estimator) -> float:
    """``trace(P)`` above which the estimator's covariance has diverged: its prior's trace
    (``2n P0`` for RLS, BCLS, IV: the data no longer determine the estimate better than the prior)."""
    lim = getattr(estimator, "trace_limit", None)
    if lim is not None:
        return float(lim)
    return float(estimator.theta.size * getattr(estimator, "P0", math.inf))
