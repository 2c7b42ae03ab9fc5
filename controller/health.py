"""Health of an estimate: at a bound of its search range, a diverging covariance, and the
frozen-time closed loop (the compensator in use against the model it was designed from).

The frozen-time loop of eq. 12-13: with ``A y = B u`` and ``L u = -P e`` (``e = y - y_d``) the
closed loop's characteristic polynomial is ``A L + B P`` (the left side of eq. 19). Pole placement
makes it ``A*`` for the estimate it solved eq. 20 with; it differs (and may be unstable) while the
lead runs, after a fallback (the last good compensator kept) or when the design saturates.

A run records the radius at every controller instant; :func:`closed_loop_radii` computes many at
once (one LAPACK call per polynomial degree on stacked companion matrices), bit-identical to
``np.roots`` one polynomial at a time, at a small fraction of its per-call cost.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["closed_loop_polynomial", "closed_loop_polynomials", "closed_loop_radius", "closed_loop_radii",
           "closed_loop_radii_few", "at_bound", "trace_limit"]


def _rows(x, n_rows: int) -> np.ndarray:
    """``x`` as ``(n_rows, m)``: one row per polynomial, or one row shared by all."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 2 and a.shape[0] == n_rows:
        return a
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[0] not in (1, n_rows):
        raise ValueError(f"expected coefficients of shape (m,) or ({n_rows}, m), got {a.shape}")
    return np.broadcast_to(a, (n_rows, a.shape[1]))


def _convolve_rows(a: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Row-wise ``np.convolve(a[i], k[i])``, bit-identical to it.

    With at most two terms per output coefficient (the shorter factor of length <= 2: the lead,
    order-2 designs) the sum is the same in any order and is computed for all rows at once; a
    longer one goes through ``np.convolve`` row by row, whose summation order (BLAS ``ddot``
    at the edges) a vectorised sum would not reproduce to the last bit.
    """
    n_rows, la = a.shape
    lk = k.shape[1]
    if la == 0 or lk == 0:
        raise ValueError("closed-loop polynomial: L and P need at least one coefficient each")
    out = np.zeros((n_rows, la + lk - 1))
    if min(la, lk) <= 2:
        if lk > la:
            a, k, la, lk = k, a, lk, la
        for j in range(lk):
            out[:, j:j + la] += a * k[:, j:j + 1]
    else:
        for i in range(n_rows):
            out[i] = np.convolve(a[i], k[i])
    return out


def closed_loop_polynomials(theta, l, p) -> np.ndarray:
    """Coefficients (in ``q^-1``, from ``q^0``) of ``A L + B P`` (eq. 19, left side), one row per
    estimate.

    Parameters
    ----------
    theta : array_like, shape (N, 2n) or (2n,)
        Estimates ``[a1..an, b1..bn]`` (``a`` dimensionless, ``b`` in counts/V).
    l : array_like, shape (N, nl) or (nl,)
        Coefficients of ``L(q^-1)`` (dimensionless), per row or shared.
    p : array_like, shape (N, np) or (np,)
        Coefficients of ``P(q^-1)`` [V/count], per row or shared.

    Returns
    -------
    ndarray, shape (N, m)
        ``m = max(n + nl, n + np)`` coefficients per row (dimensionless).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        return _polynomials(theta, l, p)


def _polynomials(theta, l, p) -> np.ndarray:
    th = np.asarray(theta, dtype=float)
    th = th[None, :] if th.ndim == 1 else th
    if th.ndim != 2 or th.shape[1] % 2:
        raise ValueError(f"theta must be [a1..an, b1..bn] per row (an even number of columns), got {th.shape}")
    n_rows, n = th.shape[0], th.shape[1] // 2
    A = np.concatenate([np.ones((n_rows, 1)), th[:, :n]], axis=1)
    B = np.concatenate([np.zeros((n_rows, 1)), th[:, n:]], axis=1)
    al = _convolve_rows(A, _rows(l, n_rows))
    bp = _convolve_rows(B, _rows(p, n_rows))
    out = np.zeros((n_rows, max(al.shape[1], bp.shape[1])))
    out[:, :al.shape[1]] += al
    out[:, :bp.shape[1]] += bp
    return out


def closed_loop_polynomial(theta, l, p) -> np.ndarray:
    """Coefficients (in ``q^-1``, from ``q^0``) of ``A L + B P`` (eq. 19, left side) for
    ``theta = [a1..an, b1..bn]``; one row of :func:`closed_loop_polynomials`."""
    return closed_loop_polynomials(np.asarray(theta, dtype=float).ravel(), np.ravel(l), np.ravel(p))[0]


def closed_loop_radii(theta, l, p) -> np.ndarray:
    """Largest ``|z|`` of the roots of ``A L + B P`` per row (arguments: see
    :func:`closed_loop_polynomials`).

    Returns
    -------
    ndarray, shape (N,)
        Dimensionless radii: ``< 1`` the frozen-time loop is stable; ``nan`` where the estimate or
        the compensator is not finite (or ``L`` starts with 0); ``inf`` where the leading
        coefficient is so small that a companion entry overflows.

    Notes
    -----
    A polynomial in ``q^-1`` with coefficients ``c`` has the z-roots of ``c`` read as a
    polynomial in ``z``. Trailing zeros are dropped (zero roots); the rows of each remaining
    degree share one ``eigvals`` call on their companion matrices, built as ``np.roots`` builds
    them, so each radius is the one ``np.roots`` gives.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        c = _polynomials(theta, l, p)
        n_rows, m = c.shape
        r = np.full(n_rows, math.nan)
        ok = np.isfinite(c).all(axis=1) & (c[:, 0] != 0.0)
        # length without the trailing zeros (ok rows have c[:, 0] != 0)
        length = m - np.argmax(c[:, ::-1] != 0.0, axis=1)
        for k in set(length[ok].tolist()):
            rows = np.flatnonzero(ok & (length == k))
            if k == 1:
                r[rows] = 0.0   # a nonzero constant: no roots
                continue
            comp = np.zeros((rows.size, k - 1, k - 1))
            comp[:, 0, :] = -c[rows, 1:k] / c[rows, :1]
            i = np.arange(k - 2)
            comp[:, i + 1, i] = 1.0
            finite = np.isfinite(comp[:, 0, :]).all(axis=1)
            if finite.all():
                r[rows] = np.abs(np.linalg.eigvals(comp)).max(axis=1)
                continue
            r[rows[~finite]] = math.inf
            if finite.any():
                r[rows[finite]] = np.abs(np.linalg.eigvals(comp[finite])).max(axis=1)
    return r


def _convolve_list(a: list, k: list) -> list:
    """``np.convolve(a, k)`` for one pair, bit-identical to it (see :func:`_convolve_rows`)."""
    if min(len(a), len(k)) > 2:
        return np.convolve(a, k).tolist()
    if len(k) > len(a):
        a, k = k, a
    out = [0.0] * (len(a) + len(k) - 1)
    for j, kj in enumerate(k):
        for i, ai in enumerate(a):
            out[i + j] += ai * kj
    return out


def closed_loop_radii_few(pairs) -> list[float]:
    """:func:`closed_loop_radii` of a few triples, the same numbers without its array overhead: a
    run that needs its radii at every row (a recorder whose rows outlive the process) calls this
    once per row.

    Parameters
    ----------
    pairs : iterable of (theta, l, p)
        Each: the estimate ``[a1..an, b1..bn]`` (``a`` dimensionless, ``b`` in counts/V), the
        coefficients of ``L(q^-1)`` (dimensionless) and of ``P(q^-1)`` [V/count].

    Returns
    -------
    list of float
        The dimensionless radius of ``A L + B P`` per triple (``nan``, ``inf`` as in
        :func:`closed_loop_radii`).
    """
    out: list[float] = []
    groups: dict[int, list[int]] = {}   # polynomial length -> positions in out
    polys: list[list[float] | None] = []
    for theta, l, p in pairs:
        th = [float(x) for x in theta]
        n = len(th) // 2
        al = _convolve_list([1.0] + th[:n], [float(x) for x in l])
        bp = _convolve_list([0.0] + th[n:], [float(x) for x in p])
        c = [0.0] * max(len(al), len(bp))
        for i, x in enumerate(al):
            c[i] += x
        for i, x in enumerate(bp):
            c[i] += x
        out.append(math.nan)
        if not all(math.isfinite(x) for x in c) or c[0] == 0.0:
            polys.append(None)
            continue
        while c[-1] == 0.0:
            c.pop()
        polys.append(c)
        groups.setdefault(len(c), []).append(len(out) - 1)
    for k, idx in groups.items():
        if k == 1:
            for i in idx:
                out[i] = 0.0
            continue
        comp = np.zeros((len(idx), k - 1, k - 1))
        for m, i in enumerate(idx):
            ci = polys[i]
            assert ci is not None  # grouped only when finite
            comp[m, 0, :] = [-x / ci[0] for x in ci[1:]]
        j = np.arange(k - 2)
        comp[:, j + 1, j] = 1.0
        finite = np.isfinite(comp[:, 0, :]).all(axis=1)
        r = np.full(len(idx), math.inf)
        if finite.any():
            r[finite] = np.abs(np.linalg.eigvals(comp[finite])).max(axis=1)
        for m, i in enumerate(idx):
            out[i] = float(r[m])
    return out


def closed_loop_radius(theta, l, p) -> float:
    """Largest ``|z|`` of the roots of ``A L + B P`` (``< 1``: the frozen-time loop is stable;
    ``nan`` if the estimate or the compensator is not finite); one row of :func:`closed_loop_radii`."""
    return float(closed_loop_radii(np.asarray(theta, dtype=float).ravel(), np.ravel(l), np.ravel(p))[0])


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
