"""Decimated signal recorder with named, unit-bearing columns, written atomically as CSV."""
from __future__ import annotations

import io
from collections.abc import Callable

import numpy as np

from common.atomic import atomic_write_text


class Recorder:
    """Preallocated columns; ``add(row)`` appends one sample, ``to_dataframe()`` returns what was
    filled.

    Column names carry their unit as a suffix (``beta_counts``, ``p_a_Pa``); :attr:`units` maps
    each name to its unit (``summary.json``), :attr:`descriptions` to what it is.

    Columns computed from the others may be left to :meth:`complete` (:meth:`defer`): ``pneumo
    run`` hands the figures' columns to its plot process first (cosim/runner.py).
    :meth:`write_csv` and :meth:`to_dataframe` complete the recorder first; :meth:`column` and
    :attr:`data` read what is there.
    """

    def __init__(self, columns: list[tuple[str, str, str]], capacity: int):
        self.names = [c[0] for c in columns]
        self.units = {c[0]: c[1] for c in columns}
        self.descriptions = {c[0]: c[2] for c in columns}
        self.data = np.full((max(capacity, 1), len(columns)), np.nan)
        self.n = 0
        self._deferred: Callable[[], None] | None = None

    def defer(self, fill: Callable[[], None]) -> None:
        """Leave ``fill`` (what writes the columns still ``nan``, e.g. the frozen-time radii of
        :class:`cosim.run_record.RunRecorder`) to :meth:`complete`."""
        if self._deferred is not None:
            raise RuntimeError("the recorder has deferred work already: complete() it first")
        self._deferred = fill

    @property
    def pending(self) -> bool:
        """Whether :meth:`defer`'s work is still to be done (some columns ``nan`` until then)."""
        return self._deferred is not None

    def complete(self) -> None:
        """Do the work left by :meth:`defer`, once (nothing when there is none)."""
        fill, self._deferred = self._deferred, None
        if fill is not None:
            fill()

    def add(self, row) -> None:
        if self.n == len(self.data):
            self.data = np.vstack([self.data, np.full_like(self.data, np.nan)])
        self.data[self.n] = row
        self.n += 1

    def add_rows(self, rows: list) -> None:
        """Append several samples at once (``rows``: equal-length lists of floats): one numpy
        conversion for all instead of one per row."""
        if not rows:
            return
        block = np.array(rows, dtype=float)
        while self.n + len(block) > len(self.data):
            self.data = np.vstack([self.data, np.full_like(self.data, np.nan)])
        self.data[self.n:self.n + len(block)] = block
        self.n += len(block)

    @property
    def durable(self) -> bool:
        """``True`` when the rows outlive this process (a file-backed array: the isolation's
        child, whose rows the parent reads back even after a crash)."""
        return isinstance(self.data, np.memmap)

    def column(self, name: str) -> np.ndarray:
        return self.data[: self.n, self.names.index(name)]

    def __contains__(self, name: str) -> bool:
        return name in self.names

    def to_dataframe(self):
        """The recorded samples as a pandas DataFrame (the columns of ``results.csv``), with
        ``df.attrs["units"]`` and ``df.attrs["descriptions"]``."""
        import pandas as pd

        self.complete()
        df = pd.DataFrame(self.data[: self.n].copy(), columns=self.names)
        df.attrs["units"] = dict(self.units)
        df.attrs["descriptions"] = dict(self.descriptions)
        return df

    def write_csv(self, path) -> None:
        self.complete()
        buf = io.StringIO()
        buf.write(",".join(self.names) + "\n")
        np.savetxt(buf, self.data[: self.n], delimiter=",", fmt="%.10g")
        atomic_write_text(path, buf.getvalue())
