"""Offline identification over recorded arrays (section 5, Fig. 3-5).

RLS with constant forgetting (eq. 16-17) gives the parameter history of Fig. 4; the exact
order-recursive least squares of :mod:`controller.lattice` gives ``J_N`` against order (Fig. 5).

``J_N`` (eq. 15) is by default the weighted least-squares cost over the *covariance window*
``k = n_max .. N-1``, the same window for every order ``N <= n_max``, nothing assumed before the
first sample (:class:`~controller.lattice.CovarianceLattice`). ``window="prewindowed"`` gives the
pre-windowed sums of :class:`~controller.lattice.LatticeFilter` (zeros assumed before ``k = 0``,
window ``k = 0 .. N-1``), where the first samples' jump from the assumed zeros dominates ``J_N``
of the higher orders.
``u`` is the compensator output [V] and ``y`` the encoder reading [counts], as in the paper
("the input to the system was actually taken as the output of the fixed gain compensator").
Numbers only: reading data files and drawing Fig. 4-5 are in :mod:`cosim.identify_io`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from common.constants import TS

from .arma import ArmaRegressor, check_order
from .lattice import WINDOWS, CovarianceLattice, LatticeFilter
from .rls import RLS

__all__ = ["IdentificationResult", "identify", "min_samples"]


def min_samples(order: int) -> int:
    """Samples needed for ``order``: ``order`` start-up samples plus two equations per parameter."""
    return order + 2 * (2 * order)


@dataclass
class IdentificationResult:
    """Result of :func:`identify`.

    Attributes
    ----------
    theta_a, theta_b : ndarray, shape (n,)
        Final ``[a1..an]`` and ``[b1..bn]`` (eq. 13).
    theta_history : ndarray, shape (N, 2n)
        Estimate after each sample (row k uses data up to y(k)).
    prediction_error : ndarray, shape (N,)
        A-priori prediction errors [counts].
    P_trace : ndarray, shape (N,)
        ``trace(P)`` after each sample.
    lattice_J : dict
        ``{order: J_N}`` at the last sample for orders ``1..lattice_nmax`` (empty if not asked).
    lattice_window : str
        ``"covariance"`` (sum over ``k = lattice_nmax .. N-1``) or ``"prewindowed"``.
    lattice_theta : dict
        ``{order: [a1..am, b1..bm]}``, the least-squares estimate of each order over the same
        window (empty if not asked, or for an order the data cannot determine).
    lattice_equations : int
        Equations in the window: ``N - lattice_nmax`` (covariance) or ``N`` (pre-windowed).
    order, forgetting, n_samples
        Settings and data size.
    """

    theta_a: np.ndarray
    theta_b: np.ndarray
    theta_history: np.ndarray
    prediction_error: np.ndarray
    P_trace: np.ndarray
    lattice_J: dict = field(default_factory=dict)
    lattice_window: str = "covariance"
    lattice_theta: dict = field(default_factory=dict)
    lattice_equations: int = 0
    order: int = 2
    forgetting: float = 1.0
    n_samples: int = 0


def _check_forgetting(forgetting) -> float:
    try:
        lam = float(forgetting)
    except (TypeError, ValueError):
        raise ValueError(f"forgetting must be a number in (0, 1], got {forgetting!r}") from None
    if not (0.0 < lam <= 1.0):
        raise ValueError(f"forgetting must be in (0, 1] (the paper used 0.95..0.99), got {lam!r}")
    return lam


def identify(u, y, order: int, forgetting: float = 1.0, lattice_nmax: int | None = None,
             P0: float = 1e6, theta0=None, window: str = "covariance", estimator: str = "rls",
             Ts: float = TS, reference=None) -> IdentificationResult:
    """Identify ``A(q^-1) y = B(q^-1) u`` (eq. 13) from input ``u`` [V] and output ``y`` [counts].

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Input and output records of equal length.
    order : int
        Model order ``n`` (1..16).
    forgetting : float, default 1.0
        RLS forgetting factor in ``(0, 1]``.
    lattice_nmax : int, optional
        Also compute ``J_N`` (eq. 15) for orders ``1..lattice_nmax`` with the lattice.
    window : {"covariance", "prewindowed"}, default "covariance"
        Window of ``J_N``: ``k = lattice_nmax .. N-1`` for every order, nothing assumed before
        the first sample (:class:`~controller.lattice.CovarianceLattice`), or ``k = 0 .. N-1``
        with zeros before ``k = 0`` (:class:`~controller.lattice.LatticeFilter`).
    P0 : float, default 1e6
        Initial covariance ``P0 * I``.
    theta0 : array_like, optional
        Initial estimate.
    estimator : str, default "rls"
        The paper's RLS (eq. 16-17) or a quantisation-robust one of
        :data:`controller.estimators.ESTIMATORS` (``"robust"`` is the recommended).
    Ts : float, default 1/91
        Sampling interval [s] (the structured estimators need it).
    reference : array_like, optional
        The desired position ``y_d(k)`` [counts], same length: the instruments of the
        instrumental-variable estimators (``"iv"``, ``"structured-iv"``).

    Raises
    ------
    ValueError
        Bad order or forgetting, unequal lengths, non-finite data, or fewer than
        :func:`min_samples` samples.
    """
    n = check_order(order, "order", 16)
    if window not in WINDOWS:
        raise ValueError(f"window must be one of {', '.join(WINDOWS)}, got {window!r}")
    lam = _check_forgetting(forgetting)
    u = np.asarray(u, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if u.size != y.size:
        raise ValueError(f"u and y must have the same length, got {u.size} and {y.size}")
    need = min_samples(n)
    if lattice_nmax is not None:
        lattice_nmax = check_order(lattice_nmax, "lattice_nmax", 16)
        need = max(need, min_samples(lattice_nmax))
    if u.size < need:
        raise ValueError(
            f"too few samples: {u.size} given, order {n}"
            + (f" and lattice order {lattice_nmax}" if lattice_nmax else "")
            + f" need at least {need}"
        )
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        bad = int(np.flatnonzero(~(np.isfinite(u) & np.isfinite(y)))[0])
        raise ValueError(f"u and y must be finite; sample {bad} is not")
    rls: Any   # RLS or any estimator of make_estimator (IV ones take the reference samples too)
    if estimator == "rls":
        rls = RLS(n, lam, P0, theta0)
    else:
        from .estimators import make_estimator

        rls = make_estimator(estimator, n, Ts, forgetting=lam, P0=P0, theta0=theta0)
    m_ref = getattr(rls, "reference_lags", 0)
    if m_ref:
        if reference is None:
            raise ValueError(f"estimator {estimator!r} uses the reference y_d as instruments: give the reference "
                             "column (pneumo identify --reference COL)")
        reference = np.asarray(reference, dtype=float).ravel()
        if reference.size != u.size or not np.all(np.isfinite(reference)):
            raise ValueError("the reference must be finite and as long as u and y")
    zref = [0.0] * m_ref
    reg = ArmaRegressor(n)
    N = u.size
    hist = np.empty((N, 2 * n))
    pe = np.zeros(N)
    tr = np.empty(N)
    for k in range(N):
        if k > 0:
            if m_ref:
                rls.update(reg.phi, y[k], zref)
            else:
                rls.update(reg.phi, y[k])
            pe[k] = rls.prediction_error
        hist[k] = rls.theta
        tr[k] = rls.trace
        reg.push(y[k], u[k])
        if m_ref:
            zref.insert(0, float(reference[k]))
            zref.pop()
    lat, lat_theta, n_eq = {}, {}, 0
    if lattice_nmax:
        cov = window == "covariance"
        lf: CovarianceLattice | LatticeFilter = (CovarianceLattice if cov else LatticeFilter)(lattice_nmax, lam)
        for k in range(N):
            lf.update(u[k], y[k])
        J = lf.J
        lat = {m: float(J[m]) for m in range(1, lattice_nmax + 1)}
        for m in range(1, lattice_nmax + 1):
            try:
                lat_theta[m] = np.asarray(lf.theta(m), dtype=float)
            except ValueError:   # not enough exciting data for this order
                pass
        n_eq = lf.n_equations if isinstance(lf, CovarianceLattice) else N
    th = rls.theta
    return IdentificationResult(th[:n].copy(), th[n:].copy(), hist, pe, tr, lat, window, lat_theta, n_eq,
                                n, lam, N)
