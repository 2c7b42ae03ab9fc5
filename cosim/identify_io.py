"""Files and figures of the offline identification (``pneumo identify``, Fig. 4-5): reading
the data columns and drawing the estimates; the numbers themselves are in
:mod:`controller.identify`, which touches no file."""
from __future__ import annotations

import numpy as np

from common.atomic import save_figure


def load_columns(csv_path, input_col: str, output_col: str):
    """The input and output columns of a CSV file with a header row, as float arrays.

    Raises ``OSError`` when the file cannot be read and ``ValueError`` for an empty file, a
    missing column (the available ones are listed) or a value that is not a finite number (its
    row, counting data rows from 1; the file line is row + 1).
    """
    import pandas as pd

    try:
        df = pd.read_csv(csv_path, dtype=str, skip_blank_lines=True, keep_default_na=False)
    except pd.errors.EmptyDataError:
        raise ValueError(f"{csv_path}: file is empty (expected a header row)") from None
    except UnicodeDecodeError:
        raise ValueError(f"{csv_path}: is not a text (CSV) file") from None
    df.columns = [str(c).strip() for c in df.columns]
    out = []
    for role, col in (("input", input_col), ("output", output_col)):
        if col not in df.columns:
            raise ValueError(f"{csv_path}: {role} column {col!r} not found; available columns: "
                             + ", ".join(repr(h) for h in df.columns))
    rows = df[[input_col, output_col]]
    rows = rows[~rows.apply(lambda r: all(not str(c).strip() for c in r), axis=1)]
    for col in (input_col, output_col):
        vals = pd.to_numeric(rows[col].str.strip(), errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(vals))
        if len(bad):
            k = int(bad[0])
            row_no = int(rows.index[k]) + 1
            raise ValueError(f"{csv_path}: row {row_no} (line {row_no + 1}): column {col!r} value "
                             f"{rows[col].iloc[k].strip()!r} is not a finite number")
        out.append(vals)
    return out[0], out[1]


def fig_theta_history(result, Ts: float | None = None):
    """The estimates against time (Fig. 4) as a Figure."""
    from matplotlib.figure import Figure

    n = result.order
    h = result.theta_history
    x = np.arange(h.shape[0]) * (Ts or 1.0)
    fig = Figure(figsize=(7, 5))
    axes = fig.subplots(2, 1, sharex=True)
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
    return fig


def fig_lattice(result):
    """``J_N`` against model order (Fig. 5) as a Figure."""
    from matplotlib.figure import Figure

    if not result.lattice_J:
        raise ValueError("result has no lattice_J: call identify(..., lattice_nmax=N)")
    orders = sorted(result.lattice_J)
    fig = Figure(figsize=(5, 3.5))
    ax = fig.subplots()
    ax.plot(orders, [result.lattice_J[m] for m in orders], "o-")
    ax.set_yscale("log")
    ax.set_xlabel("model order")
    ax.set_ylabel("J_N")
    ax.set_xticks(orders)
    ax.set_title(f"Performance index at step {result.n_samples} ({result.lattice_window} window)")
    ax.grid(True, alpha=0.3)
    return fig


def plot_theta_history(result, path, Ts: float | None = None) -> None:
    """:func:`fig_theta_history` written atomically to ``path``."""
    save_figure(fig_theta_history(result, Ts), path)


def plot_lattice(result, path) -> None:
    """:func:`fig_lattice` written atomically to ``path``."""
    save_figure(fig_lattice(result), path)


__all__ = ["load_columns", "fig_theta_history", "fig_lattice", "plot_theta_history", "plot_lattice"]
