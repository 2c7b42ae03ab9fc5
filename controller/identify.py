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
"""
from __future__ import annotations

import csv
import math
import os
import tempfile
from dataclasses import dataclass, field

import numpy as np

from .arma import ArmaRegressor, check_order
from .lattice import WINDOWS, CovarianceLattice, LatticeFilter
from .rls import RLS

__all__ = ["IdentificationResult", "identify", "load_columns", "min_samples",
           "plot_theta_history", "plot_lattice"]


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
             P0: float = 1e6, theta0=None, window: str = "covariance") -> IdentificationResult:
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
    rls = RLS(n, lam, P0, theta0)
    reg = ArmaRegressor(n)
    N = u.size
    hist = np.empty((N, 2 * n))
    pe = np.zeros(N)
    tr = np.empty(N)
    for k in range(N):
        if k > 0:
            rls.update(reg.phi, y[k])
            pe[k] = rls.prediction_error
        hist[k] = rls.theta
        tr[k] = rls.trace
        reg.push(y[k], u[k])
    lat = {}
    if lattice_nmax:
        lf = (CovarianceLattice if window == "covariance" else LatticeFilter)(lattice_nmax, lam)
        for k in range(N):
            lf.update(u[k], y[k])
        J = lf.J
        lat = {m: float(J[m]) for m in range(1, lattice_nmax + 1)}
    th = rls.theta
    return IdentificationResult(th[:n].copy(), th[n:].copy(), hist, pe, tr, lat, window, n, lam, N)


def load_columns(csv_path, input_col: str, output_col: str):
    """Read the input and output columns of a CSV file with a header row.

    Returns
    -------
    u, y : ndarray
        As floats.

    Raises
    ------
    OSError
        File cannot be read.
    ValueError
        Empty file, missing column (the available ones are listed) or non-numeric value (row
        number given, counting data rows from 1; the file line is row + 1).
    """
    with open(csv_path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(f"{csv_path}: file is empty (expected a header row)") from None
        idx = {}
        for role, col in (("input", input_col), ("output", output_col)):
            if col not in header:
                raise ValueError(
                    f"{csv_path}: {role} column {col!r} not found; available columns: "
                    + ", ".join(repr(h) for h in header)
                )
            idx[role] = header.index(col)
        u, y = [], []
        for row_no, row in enumerate(reader, start=1):
            if not row or all(not c.strip() for c in row):
                continue
            vals = []
            for role in ("input", "output"):
                j = idx[role]
                cell = row[j].strip() if j < len(row) else ""
                try:
                    v = float(cell)
                except ValueError:
                    v = math.nan
                if not math.isfinite(v):
                    col = input_col if role == "input" else output_col
                    raise ValueError(
                        f"{csv_path}: row {row_no} (line {row_no + 1}): column {col!r} value "
                        f"{cell!r} is not a finite number"
                    )
                vals.append(v)
            u.append(vals[0])
            y.append(vals[1])
    return np.array(u), np.array(y)


def _atomic_savefig(fig, path) -> None:
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    ext = os.path.splitext(path)[1].lstrip(".") or "png"
    fd, tmp = tempfile.mkstemp(prefix=".tmp_", suffix="." + ext, dir=d)
    os.close(fd)
    try:
        fig.savefig(tmp, format=ext, dpi=110)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def plot_theta_history(result: IdentificationResult, path, Ts: float | None = None) -> None:
    """Plot the estimates against sample (Fig. 4) to ``path`` (written atomically)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = result.order
    h = result.theta_history
    x = np.arange(h.shape[0]) * (Ts or 1.0)
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for i in range(n):
        axes[0].plot(x, h[:, i], label=f"a{i + 1}")
        axes[1].plot(x, h[:, n + i], label=f"b{i + 1}")
    axes[0].set_ylabel("a_i")
    axes[1].set_ylabel("b_i [counts/V]")
    axes[1].set_xlabel("time [s]" if Ts else "time step")
    for ax in axes:
        ax.legend(loc="best", fontsize="small")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"Parameter estimates, order {n}, lambda = {result.forgetting:g}")
    try:
        _atomic_savefig(fig, path)
    finally:
        plt.close(fig)


def plot_lattice(result: IdentificationResult, path) -> None:
    """Plot ``J_N`` against model order (Fig. 5) to ``path`` (written atomically)."""
    if not result.lattice_J:
        raise ValueError("result has no lattice_J: call identify(..., lattice_nmax=N)")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    orders = sorted(result.lattice_J)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(orders, [result.lattice_J[m] for m in orders], "o-")
    ax.set_yscale("log")
    ax.set_xlabel("model order")
    ax.set_ylabel("J_N")
    ax.set_xticks(orders)
    ax.set_title(f"Performance index at step {result.n_samples} ({result.lattice_window} window)")
    ax.grid(True, alpha=0.3)
    try:
        _atomic_savefig(fig, path)
    finally:
        plt.close(fig)
