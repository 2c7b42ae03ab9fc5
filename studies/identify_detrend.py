"""Removing the operating point before offline identification (``pneumo identify --detrend``).

The ARMA model of eq. 13 has no constant term: data recorded about an operating point (the arm at
~600 counts, a compensator output with a gravity bias) fit it only after the point is removed; left
in, the offset is absorbed into the estimates (on paper-fig3's data a2 = 0.04 instead of 0.88).
"""
from __future__ import annotations

import numpy as np

#: a column's mean larger than this times its standard deviation is "large against the signal"
LARGE_MEAN = 1.0


def detrend(columns, names, mode: str = "mean"):
    """``(columns, info)``: the columns with their means removed (``mode="mean"``) or as given
    (``"none"``), and ``info = {"mode", "mean": {name: mean}, "std": {name: std}, "notes": [...]}``.

    A note names each column whose mean exceeds :data:`LARGE_MEAN` times its standard deviation:
    with ``"mean"`` that it was removed, with ``"none"`` that it was left in and biases the fit.
    """
    if mode not in ("mean", "none"):
        raise ValueError(f"--detrend {mode!r}: give 'mean' or 'none'")
    means: dict[str, float] = {}
    stds: dict[str, float] = {}
    notes: list[str] = []
    info = {"mode": mode, "mean": means, "std": stds, "notes": notes}
    out = []
    for x, name in zip(columns, names):
        x = np.asarray(x, dtype=float)
        m, sd = float(np.mean(x)), float(np.std(x))
        means[name], stds[name] = m, sd
        large = abs(m) > LARGE_MEAN * sd
        if mode == "mean":
            out.append(x - m)
            if large:
                notes.append(f"column {name!r}: removed its mean {m:.6g}, {abs(m) / sd if sd > 0 else np.inf:.3g} "
                                     "x its standard deviation (an operating point, not part of the ARMA model)")
        else:
            out.append(x)
            if large:
                notes.append(f"column {name!r} has a mean of {m:.6g}, {abs(m) / sd if sd > 0 else np.inf:.3g} x "
                                     "its standard deviation, left in (--detrend none): the ARMA model (eq. 13) has no "
                                     "constant term, so the estimates absorb the offset; --detrend mean removes it")
    return out, info
