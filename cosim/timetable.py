"""Time tables: inputs given as a CSV file with a ``time`` column and one column per signal.

Used for the further inputs of a plant (``[plant.inputs]`` in a scenario) and by
``pneumo fmu simulate --input``. Between rows the value is interpolated linearly
(``"linear"``) or held from the last row at or before ``t`` (``"hold"``, zero-order hold);
before the first row and after the last the end values are held.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

INTERPOLATIONS = ("linear", "hold")


class TimeTableError(ValueError):
    """A time table file is unreadable or malformed; the message names the file, row and column."""


class TimeTable:
    """``table(t)`` -> values of every column at time ``t`` (scalar) or times ``t`` (array: rows)."""

    def __init__(self, time, values, names, interpolation: str = "linear", origin: str = "time table"):
        if interpolation not in INTERPOLATIONS:
            raise TimeTableError(f"{origin}: interpolation = {interpolation!r}; use 'linear' or 'hold'")
        self.t = np.asarray(time, dtype=float)
        self.values = np.asarray(values, dtype=float).reshape(len(self.t), -1)
        self.names = list(names)
        self.interpolation = interpolation
        self.origin = origin
        if len(self.t) == 0:
            raise TimeTableError(f"{origin}: no rows; give at least one row of values")
        if np.any(np.diff(self.t) < 0):
            k = int(np.argmax(np.diff(self.t) < 0)) + 1
            raise TimeTableError(f"{origin}: the time column must not decrease (row {k + 1} has "
                                 f"{self.t[k]:g} after {self.t[k - 1]:g})")

    @classmethod
    def from_csv(cls, path, interpolation: str = "linear", columns=None) -> "TimeTable":
        """Read ``path``; ``columns`` restricts (and orders) the signal columns."""
        p = Path(path)
        origin = f"time table '{p}'"
        try:
            with open(p, newline="", encoding="utf-8") as fh:
                rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
        except OSError as exc:
            raise TimeTableError(f"{origin}: cannot be read ({exc.strerror or exc}); check the path") from None
        except UnicodeDecodeError:
            raise TimeTableError(f"{origin}: is not a text (CSV) file") from None
        if not rows:
            raise TimeTableError(f"{origin}: is empty; it needs a header with a 'time' column")
        header = [h.strip() for h in rows[0]]
        if "time" not in header:
            raise TimeTableError(f"{origin}: has no 'time' column (header: {', '.join(header)})")
        it = header.index("time")
        names = [h for i, h in enumerate(header) if i != it]
        if columns is not None:
            missing = [c for c in columns if c not in names]
            if missing:
                raise TimeTableError(f"{origin}: has no column {', '.join(repr(m) for m in missing)} "
                                     f"(columns: {', '.join(names) or 'none'})")
            names = list(columns)
        idx = [header.index(n) for n in names]
        t, vals = [], []
        for k, r in enumerate(rows[1:], start=2):
            if len(r) != len(header):
                raise TimeTableError(f"{origin}: row {k} has {len(r)} fields, the header has {len(header)}")
            try:
                t.append(float(r[it]))
                vals.append([float(r[i]) for i in idx])
            except ValueError:
                raise TimeTableError(f"{origin}: row {k} holds a value that is not a number") from None
            if not all(math.isfinite(x) for x in [t[-1], *vals[-1]]):
                raise TimeTableError(f"{origin}: row {k} holds a non-finite value")
        if not t:
            raise TimeTableError(f"{origin}: no rows; give at least one row of values")
        return cls(t, np.array(vals).reshape(len(t), len(names)), names, interpolation, origin)

    def __call__(self, t):
        scalar = np.ndim(t) == 0
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if self.interpolation == "linear":
            out = np.column_stack([np.interp(tt, self.t, self.values[:, j]) for j in range(self.values.shape[1])])
        else:
            k = np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, len(self.t) - 1)
            out = self.values[k]
        out = out.reshape(len(tt), -1)
        return out[0] if scalar else out

    def column(self, name: str) -> "TimeTable":
        """A one-column table of ``name``."""
        j = self.names.index(name)
        return TimeTable(self.t, self.values[:, j:j + 1], [name], self.interpolation, self.origin)
