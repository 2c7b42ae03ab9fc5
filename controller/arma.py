"""ARMA (ARX) input-output model of section 5, eq. 13-14 and eq. 18.

Conventions used throughout :mod:`controller`:

* ``A(q^-1) = 1 + a1 q^-1 + ... + an q^-n`` and ``B(q^-1) = b1 q^-1 + ... + bn q^-n`` (no
  direct feed-through, eq. 13), so ``y(k+1) = theta^T phi(k)`` (eq. 14) with
  ``theta = [a1..an, b1..bn]`` and ``phi(k) = [-y(k)..-y(k-n+1), u(k)..u(k-n+1)]``.
* ``y`` is in encoder counts and ``u`` in volts (output of the D/A).
* Signals before the first sample are zero ("pre-windowing").
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["ArmaRegressor", "arma_simulate", "reduced_arma", "check_order"]


def check_order(n, name: str = "n", n_max: int = 32) -> int:
    """Validate a model order (positive integer up to ``n_max``)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= n_max:
        raise ValueError(f"{name} must be an integer in 1..{n_max}, got {n!r}")
    return int(n)


class ArmaRegressor:
    """Regressor ``phi(k)`` of eq. 14 kept up to date sample by sample.

    Parameters
    ----------
    n : int
        Model order; ``phi`` has ``2n`` entries.

    Notes
    -----
    ``push(y(k), u(k))`` makes ``phi`` equal ``phi(k)``, the regressor that predicts ``y(k+1)``.
    The returned array is an internal buffer: copy it if you keep it across pushes.
    """

    def __init__(self, n: int):
        self.n = check_order(n)
        self._phi = np.zeros(2 * self.n)

    def reset(self) -> None:
        """Zero the past (pre-windowing)."""
        self._phi[:] = 0.0

    def push(self, y: float, u: float) -> None:
        """Shift in the newest output ``y`` [counts] and input ``u`` [V]."""
        n, phi = self.n, self._phi
        if n > 1:
            phi[1:n] = phi[0:n - 1]
            phi[n + 1:] = phi[n:2 * n - 1]
        phi[0] = -y
        phi[n] = u

    @property
    def phi(self) -> np.ndarray:
        """Current regressor ``[-y(k)..-y(k-n+1), u(k)..u(k-n+1)]``."""
        return self._phi


def arma_simulate(a, b, u) -> np.ndarray:
    """Simulate ``A(q^-1) y = B(q^-1) u`` (eq. 13) from rest (zero past inputs and outputs).

    Parameters
    ----------
    a : array_like, shape (n,)
        ``[a1..an]`` (the leading 1 of A is implied).
    b : array_like, shape (n,)
        ``[b1..bn]`` (B has no ``q^0`` term).
    u : array_like, shape (N,)
        Input [V].

    Returns
    -------
    y : ndarray, shape (N,)
        Output [counts]; ``y[0] = 0`` because B has no direct feed-through.
    """
    from scipy.signal import lfilter  # imported here: scipy.signal costs ~1 s to import

    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    u = np.asarray(u, dtype=float).ravel()
    if a.size != b.size or a.size == 0:
        raise ValueError(f"a and b must have the same nonzero length n, got {a.size} and {b.size}")
    return lfilter(np.r_[0.0, b], np.r_[1.0, a], u)


def reduced_arma(J_hat: float, tau: float, Ts: float):
    """ARMA coefficients of the reduced third-order plant, eq. 18.

    The plant is ``beta(s) / u(s) = 1 / (J_hat s^2 (tau s + 1))``: the arm as a pure inertia
    ``F = J_hat beta''`` driven through the first-order pressure loop of eq. 11, sampled with a
    zero-order hold on the input. With ``E = exp(-Ts/tau)``::

        a1 = -2 - E,   a2 = 1 + 2E,   a3 = -E
        b1 = [ tau^2 (1 - E) - Ts tau         + Ts^2 / 2      ] / J_hat
        b2 = [ 2 tau^2 (E - 1) + Ts tau (1 + E) + Ts^2 (1 - E)/2 ] / J_hat
        b3 = [ tau^2 (1 - E) - Ts tau E       - Ts^2 E / 2    ] / J_hat

    Derivation: ``G(z) = (1 - z^-1) Z{G(s)/s}`` with
    ``G(s)/s = (1/J_hat) [1/s^3 - tau/s^2 + tau^2/s - tau^2/(s + 1/tau)]``; over the common
    denominator ``(z-1)^2 (z-E)`` the ``tau^2`` terms combine to ``tau^2 (1-E) (z-1)^2``.
    The OCR of the paper lost the operator before the last term of b2; the derivation gives ``+``
    (checked against :func:`scipy.signal.cont2discrete` in the tests).

    Parameters
    ----------
    J_hat : float
        Effective inertia [V s^2 / count] (input in volts, output in counts), ``> 0``.
    tau : float
        Pressure-loop time constant [s], ``> 0`` (eq. 10).
    Ts : float
        Sampling interval [s], ``> 0`` (1/91 s in the paper).

    Returns
    -------
    a, b : ndarray, shape (3,)
        ``[a1, a2, a3]`` and ``[b1, b2, b3]`` [counts/V].
    """
    for name, v in (("J_hat", J_hat), ("tau", tau), ("Ts", Ts)):
        if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    J, t, T = float(J_hat), float(tau), float(Ts)
    E = math.exp(-T / t)
    # 1 - E computed with expm1 so that tau >> Ts keeps its digits.
    omE = -math.expm1(-T / t)
    a = np.array([-2.0 - E, 1.0 + 2.0 * E, -E])
    b = np.array([
        t * t * omE - T * t + 0.5 * T * T,
        -2.0 * t * t * omE + T * t * (1.0 + E) + 0.5 * T * T * omE,
        t * t * omE - T * t * E - 0.5 * T * T * E,
    ]) / J
    return a, b
