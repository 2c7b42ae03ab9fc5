"""A figure to draw as data: which ``plot_*`` function, its arguments, the file it writes.

:mod:`cosim.result_files` describes a run's figures as :class:`FigureJob` objects; they are drawn
here, in this process (:class:`InProcess`, what the Python API does), or by the plot process of
:mod:`cosim.plot_worker` (what ``pneumo run`` does), which gets them pickled. Either way the same
function draws the same figure from the same numbers, so the files are the same byte for byte.
A job whose first argument is :class:`Expected` (placeholder columns) describes a figure before
its data, from which the plot process builds the figure's frame (:meth:`FigureJob.build_frame`).
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class FigureError(RuntimeError):
    """A figure could not be drawn (the message names the figure and the cause)."""


@dataclass(frozen=True)
class FigureJob:
    """``func(*args, **kwargs)`` writes the figure ``path``; ``func`` is ``"module:name"`` (a
    function of :mod:`cosim.plots` or :mod:`cosim.identify_io`), so that a job pickles as data."""

    func: str
    args: tuple
    path: Path
    kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """The file name (what ``summary.json``'s ``plots`` lists)."""
        return Path(self.path).name

    def draw(self, frame=None) -> str:
        """Draw and write the figure (into ``frame``, its :meth:`build_frame`, when given and the
        data fit it); returns :attr:`name`."""
        module, _, fn = self.func.partition(":")
        kwargs = self.kwargs if frame is None else dict(self.kwargs, frame=frame)
        getattr(importlib.import_module(module), fn)(*self.args, **kwargs)
        return self.name

    def build_frame(self):
        """The figure of this job built ahead of its data (:class:`cosim.plots.Frame`; the first
        argument holds placeholder columns, :class:`Expected`), or None for a figure without a
        frame (the module's ``FRAMES`` has none for ``func``)."""
        module, _, fn = self.func.partition(":")
        build = getattr(importlib.import_module(module), "FRAMES", {}).get(fn)
        return None if build is None else build(*self.args, **self.kwargs)

    def same_figure(self, other: FigureJob) -> bool:
        """Whether ``other`` is this figure but for its data (the first argument): what lets a
        frame built from one be filled with the data of the other."""
        return (self.func, self.path, self.args[1:], self.kwargs) == (other.func, other.path, other.args[1:],
                                                                     other.kwargs)


class Columns:
    """The recorded columns a figure reads (``column(name)``, ``n``), as plain arrays: what a
    :class:`cosim.recorder.Recorder` holds, without its preallocated rows or file mapping, to be
    pickled to the plot process."""

    def __init__(self, columns: dict):
        self._columns = columns
        self.names = list(columns)
        self.n = len(next(iter(columns.values()))) if columns else 0

    @classmethod
    def of(cls, recorder) -> Columns:
        """A copy of every column of ``recorder``."""
        import numpy as np

        return cls({name: np.array(recorder.column(name)) for name in recorder.names})

    def column(self, name: str):
        return self._columns[name]

    def __contains__(self, name: str) -> bool:
        return name in self._columns


class Expected:
    """Placeholder columns of the expected shape of a run's records (``n`` rows over ``t_end``
    seconds; every column but time is ones): the data a figure's frame is built with before the
    run has its own (:meth:`FigureJob.build_frame`)."""

    def __init__(self, n: int, t_end: float):
        self.n = max(int(n), 2)
        self.t_end = float(t_end)

    def column(self, name: str):
        import numpy as np

        return np.linspace(0.0, self.t_end, self.n) if name == "t_s" else np.ones(self.n)


def draw_here(job: FigureJob) -> str:
    """Draw ``job`` in this process; an error other than a file error (which names its file
    already) is re-raised naming the figure: ``ValueError`` as a ValueError (a usage error, exit 2
    in the command line, as before), anything else as :class:`FigureError`."""
    try:
        return job.draw()
    except (OSError, KeyboardInterrupt, MemoryError):
        raise
    except ValueError as exc:
        raise ValueError(f"the figure {job.name} could not be drawn: {exc}") from exc
    except Exception as exc:
        raise FigureError(f"the figure {job.name} could not be drawn: {type(exc).__name__}: {exc}") from exc


class Pending:
    """Figures submitted; :meth:`result` waits for them and returns their file names in the order
    submitted."""

    def result(self) -> list[str]:  # pragma: no cover - interface
        raise NotImplementedError


class _Later(Pending):
    def __init__(self, jobs: list[FigureJob]):
        self._jobs = list(jobs)

    def result(self) -> list[str]:
        return [draw_here(j) for j in self._jobs]


class InProcess:
    """Draws in this process, when :meth:`Pending.result` is called (not at submission: the run
    writes its results first, so that a failing figure never loses them)."""

    def submit(self, jobs: list[FigureJob]) -> Pending:
        return _Later(jobs)

    def prepare(self, frames: list[FigureJob]) -> None:
        """Nothing built ahead: each figure is drawn from scratch (the same files)."""

    def abort(self) -> None:
        """Nothing runs in the background."""


IN_PROCESS = InProcess()
