"""Files and figures of the offline identification (``pneumo identify``, Fig. 4-5): reading
the data columns and drawing the estimates; the numbers themselves are in
:mod:`controller.identification`, which touches no file."""
from __future__ import annotations

import numpy as np

from common.atomic import save_figure


#: most data rows ``identify`` reads (the size of the longest run a scenario may record)
MAX_ROWS = 5_000_000
#: largest magnitude of a value: the estimator's products of samples (and with its covariance)
#: must stay inside float64's range (1.8e308), or the estimates come out NaN
MAX_ABS = 1e100


def load_columns(csv_path, input_col: str, output_col: str):
    """The input and output columns of a CSV file with a header row, as float arrays.

    Raises ``OSError`` when the file cannot be read and ``ValueError`` for an empty file, a
    missing column (the available ones are listed), no data rows, more than :data:`MAX_ROWS` rows
    or a value that is not a finite number (its row, counting data rows from 1; the file line is
    row + 1).

    Only the two columns are parsed, by pandas' C parser straight to floats; the slower reading as
    text, which finds the offending row, runs only when that fails (a bad or missing value).
    """
    import pandas as pd

    def read(**kw):
        try:
            return pd.read_csv(csv_path, skip_blank_lines=True, **kw)
        except pd.errors.EmptyDataError:
            raise ValueError(f"{csv_path}: file is empty (expected a header row)") from None
        except UnicodeDecodeError:
            raise ValueError(f"{csv_path}: is not a text (CSV) file") from None

    header = read(nrows=0, dtype=str).columns
    names = {str(c).strip(): c for c in header}
    for role, col in (("input", input_col), ("output", output_col)):
        if col not in names:
            raise ValueError(f"{csv_path}: {role} column {col!r} not found; available columns: "
                             + ", ".join(repr(h) for h in names))
    cols = [names[input_col], names[output_col]]
    try:
        df = read(usecols=cols, dtype=np.float64, na_filter=False, nrows=MAX_ROWS + 1)
        vals = [df[c].to_numpy(dtype=float) for c in cols]
        ok = all((np.abs(v) <= MAX_ABS).all() for v in vals)  # False for NaN and inf too
    except (ValueError, TypeError):
        ok = False
    if not ok:
        vals = _text_columns(read(usecols=cols, dtype=str, keep_default_na=False, nrows=MAX_ROWS + 1), cols, csv_path)
    if len(vals[0]) > MAX_ROWS:
        raise ValueError(f"{csv_path}: more than {MAX_ROWS} data rows; the limit is {MAX_ROWS} rows: identify a "
                         "shorter window of the data (or decimate it)")
    if not len(vals[0]):
        raise ValueError(f"{csv_path}: no data rows below the header")
    return vals[0], vals[1]


def _text_columns(df, cols, csv_path):
    """The columns read as text: rows blank in both skipped, the first bad value reported."""
    import pandas as pd

    text = {c: df[c].astype(str).str.strip() for c in cols}
    keep = ~((text[cols[0]] == "") & (text[cols[1]] == ""))
    out = []
    for c in cols:
        t = text[c][keep]
        vals = pd.to_numeric(t, errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(vals))
        if len(bad):
            k = int(bad[0])
            row_no = int(t.index[k]) + 1
            raise ValueError(f"{csv_path}: row {row_no} (line {row_no + 1}): column {str(c).strip()!r} value "
                             f"{t.iloc[k]!r} is not a finite number")
        big = np.flatnonzero(np.abs(vals) > MAX_ABS)
        if len(big):
            k = int(big[0])
            row_no = int(t.index[k]) + 1
            raise ValueError(f"{csv_path}: row {row_no} (line {row_no + 1}): column {str(c).strip()!r} value "
                             f"{t.iloc[k]!r} is larger in magnitude than {MAX_ABS:g}: rescale the column (the "
                             "estimator's products of samples would overflow)")
        out.append(vals)
    return out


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
