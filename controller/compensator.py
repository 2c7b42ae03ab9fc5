"""Discrete polynomial compensator ``L(q^-1) u = -P(q^-1) e`` (eq. 12).

``e(k) = y(k) - y_d(k)`` is the position error [counts] and ``u`` the D/A voltage [V].
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["PolynomialCompensator"]


def _coeffs(l, p):
    l = [float(v) for v in np.asarray(l, dtype=float).ravel()]
    p = [float(v) for v in np.asarray(p, dtype=float).ravel()]
    if not l or l[0] == 0.0:
        raise ValueError("l must be non-empty with l[0] != 0 (L is normally monic, l[0] = 1)")
    if not p:
        raise ValueError("p must be non-empty")
    if not all(map(math.isfinite, l + p)):
        raise ValueError("l and p must be finite")
    return l, p


class PolynomialCompensator:
    """``L(q^-1) u(k) = -P(q^-1) e(k)`` (eq. 12), i.e.
    ``u(k) = (-sum_j p_j e(k-j) - sum_{i>=1} l_i u(k-i)) / l_0``.

    Parameters
    ----------
    l : array_like
        ``[l0, l1, ...]`` coefficients of ``L(q^-1)``, ``l0 != 0`` (monic in the pole-placement
        design, ``l0 = 1``).
    p : array_like
        ``[p0, p1, ...]`` coefficients of ``P(q^-1)`` [V/count].
    history : int, optional
        Number of past samples kept (default: enough for the given polynomials). Keep it at
        least the largest order you will switch to so that :meth:`set_coefficients` is bumpless.
    u_limit : float, optional
        If given, ``u`` is clipped to ``[-u_limit, u_limit]`` [V] *before* it is stored, so the
        compensator remembers what the actuator really received (anti-windup).
    """

    def __init__(self, l, p, history: int | None = None, u_limit: float | None = None):
        self._l, self._p = _coeffs(l, p)
        need = max(len(self._l), len(self._p))
        self._hist = max(need, int(history or 0))
        if u_limit is not None and not (float(u_limit) > 0):
            raise ValueError(f"u_limit must be > 0 [V] or None, got {u_limit!r}")
        self.u_limit = None if u_limit is None else float(u_limit)
        self.reset()

    def reset(self) -> None:
        """Zero the stored past errors and inputs."""
        self._e = [0.0] * self._hist   # e(k-1), e(k-2), ...
        self._u = [0.0] * self._hist   # u(k-1), u(k-2), ...

    def set_coefficients(self, l, p) -> None:
        """Replace ``L`` and ``P`` keeping the past signals (bumpless switch)."""
        l, p = _coeffs(l, p)
        need = max(len(l), len(p))
        if need > self._hist:
            self._e += [0.0] * (need - self._hist)
            self._u += [0.0] * (need - self._hist)
            self._hist = need
        self._l, self._p = l, p

    def output(self, e: float) -> float:
        """``u(k)`` for the error ``e(k)`` without advancing the state."""
        l, p, eh, uh = self._l, self._p, self._e, self._u
        acc = -p[0] * e
        for j in range(1, len(p)):
            acc -= p[j] * eh[j - 1]
        for i in range(1, len(l)):
            acc -= l[i] * uh[i - 1]
        u = acc / l[0]
        if self.u_limit is not None:
            u = min(max(u, -self.u_limit), self.u_limit)
        return u

    def commit(self, e: float, u: float) -> None:
        """Store ``e(k)`` and the input ``u(k)`` the plant actually received."""
        self._e.insert(0, float(e))
        self._e.pop()
        self._u.insert(0, float(u))
        self._u.pop()

    def step(self, e: float) -> float:
        """Compute ``u(k)`` [V] from ``e(k) = y(k) - y_d(k)`` [counts] and advance."""
        u = self.output(float(e))
        self.commit(e, u)
        return u

    @property
    def l(self) -> np.ndarray:
        return np.array(self._l)

    @property
    def p(self) -> np.ndarray:
        return np.array(self._p)
