"""The plot process itself: :func:`serve`, in a fork of the command (cosim/plot_fork.py) or a
fresh interpreter (``python -m cosim.plot_child FOLDER``), started by
:class:`cosim.plot_worker.PlotWorker` (whose docstring describes the protocol).

It imports what drawing needs while the command sets up (:func:`warm_up`), builds and draws the
frames of the run's figures it is sent while the command simulates (:class:`Frames`), then draws
each submission of :class:`~cosim.figure_jobs.FigureJob` objects it is sent, into their frames,
side by side in forks of itself when asked (:func:`draw_all`; on two cores the fork made ahead,
once the frames are built, which lays out the second group's frames in turns with this process:
:class:`cosim.plot_drawing._Drawer`), and answers with the file names or the errors.
"""
from __future__ import annotations

import os
import pickle
import shutil
import signal
import sys
from pathlib import Path

from .figure_jobs import FigureJob
from .plot_drawing import _Drawer, _drawer_main, cores, draw_all, reap

#: the cyclic collector's threshold of the command line (pneumo_cli.GC_THRESHOLD): the imports
#: allocate objects that all survive
_GC_THRESHOLD = (200_000, 30, 30)


def _stop_drawing(signum, frame):
    raise SystemExit(0)


class _Inbox:
    """The command's messages on ``fd`` (a pipe): each a pickle after its length (8 bytes, little
    endian), read with ``os.read`` into a buffer of this process's own, so that :meth:`waiting`
    also sees a message already read from the pipe (a buffered file's ``select`` would not)."""

    def __init__(self, fd: int):
        self._fd = fd
        self._buf = b""

    def waiting(self) -> bool:
        """Whether the command has sent something (a message, or EOF) not yet taken."""
        import select

        if self._buf:
            return True
        try:
            return bool(select.select([self._fd], [], [], 0)[0])
        except (OSError, ValueError):  # no select on this pipe: nothing done ahead of the jobs
            return True

    def wait_with(self, fd: int) -> None:
        """Until the command sends something or ``fd`` is readable."""
        import select

        if not self._buf:
            try:
                select.select([self._fd, fd], [], [])
            except (OSError, ValueError):
                pass

    def _read(self, n: int) -> bytes | None:
        while len(self._buf) < n:
            chunk = os.read(self._fd, 1 << 16)
            if not chunk:
                return None
            self._buf += chunk
        out, self._buf = self._buf[:n], self._buf[n:]
        return out

    def get(self):
        """The next message (waits for it); None at EOF."""
        head = self._read(8)
        data = None if head is None else self._read(int.from_bytes(head, "little"))
        return None if data is None else pickle.loads(data)


def warm_up() -> None:
    """Before any figure: numpy, matplotlib (without its property tables of ``set()``'s
    docstrings: :func:`no_property_tables`), :mod:`cosim.plots` and what a first figure imports
    lazily (the Agg canvas, Pillow's formats), while the command still sets up. The rest of the
    head start is the frames (:class:`Frames`): a first figure costs twice the next one, most of
    it matplotlib setting up each artist class's property table on first use, paid by the first
    frame. (The throw-away figures this warm-up built before there were frames are not needed:
    every run of ``pneumo run`` that uses the plot process sends its frames.)"""
    no_property_tables()
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401 - with the Axes classes: most of matplotlib's import
    import numpy  # noqa: F401
    import PIL.Image

    from . import plots  # noqa: F401

    PIL.Image.preinit()


def _empty_table(artist) -> str:
    return ""


def no_property_tables() -> bool:
    """As matplotlib defines each Artist class at import, it writes the table of the class's
    settable properties into the docstring of its ``set()`` (``matplotlib.artist.kwdoc``, which
    parses every setter's docstring): about a third of its import (measured 0.64-0.68 s -> 0.36-0.47
    s of CPU for ``import matplotlib.backends.backend_agg, matplotlib.figure`` on a slow moment of
    the 2-core VM), for help text this process, which only draws, never shows. Here that table is
    empty. Drawing never reads it: the files are the same byte for byte as those the command draws
    itself (tests/test_plot_worker.py, test_plot_frames.py). Only in the plot process, before
    matplotlib's artist classes exist; nothing is changed when they exist already or matplotlib has
    no ``kwdoc`` (then it imports as usual). Returns whether the table is empty."""
    if "matplotlib.lines" in sys.modules:  # the artist classes are defined: too late, and not ours
        return False
    import matplotlib.artist

    if not callable(getattr(matplotlib.artist, "kwdoc", None)):
        return False
    matplotlib.artist.kwdoc = _empty_table
    return True


class Frames:
    """The frames of the figures to come (:class:`cosim.plots.Frame`), built and then laid out one
    step at a time (:meth:`step`) while no job is waiting; :meth:`take` gives a job its frame.
    ``prefork``: the second group's frames laid out and then drawn by a fork made once all are
    built (:class:`_Drawer`, where there are two groups); ``private``: the file descriptors such a
    fork points at /dev/null (the command's pipes: it never reads nor answers the command)."""

    def __init__(self, prefork: bool = False, private: tuple[int, ...] = ()):
        self._built: dict[str, tuple[FigureJob, object]] = {}
        self._to_build: list[FigureJob] = []
        self._to_draw: list = []
        self._specs: list[FigureJob] = []
        self._prefork, self._private = prefork, private
        self._ahead = False  # the frames of a run are being made (until the data come)
        self._drawers_turn = False  # the drawer's step of the layout next, then this process's
        #: the drawer made ahead (:class:`_Drawer`), or None
        self.drawer: _Drawer | None = None
        #: the submission number of the frames being made (their answer is due), or None
        self.seq: int | None = None
        #: (file name, "built" or "laid out") of each frame made ahead
        self.made: list[tuple[str, str]] = []

    def expect(self, seq: int, specs: list[FigureJob]) -> None:
        """The frames of a new run: those of an earlier run are dropped."""
        self.drop_drawer()
        self._built.clear()
        self._to_build, self._to_draw, self._specs = list(specs), [], list(specs)
        self.seq, self.made, self._ahead = seq, [], True

    def pending(self) -> bool:
        drawing = self._ahead and self.drawer is not None and self.drawer.state != "laid out"
        return bool(self._to_build or self._to_draw or drawing)

    def wait_fd(self) -> int | None:
        """The pipe to wait on (with the command's) while the drawer takes a step of its layout,
        else None."""
        if self.drawer is None or self.drawer.state != "lays out":
            return None
        return self.drawer.done

    def stop(self) -> None:
        """The data have come: nothing more built or laid out ahead (what is built is used)."""
        self._to_build, self._to_draw = [], []
        self._ahead = False

    def claim_drawer(self) -> _Drawer | None:
        """The drawer for the jobs that came (used once), or None."""
        drawer, self.drawer = self.drawer, None
        return drawer

    def drop_drawer(self, kill: bool = False) -> None:
        if self.drawer is not None:
            self.drawer.end(kill)
            self.drawer = None

    def _drawer_step(self, times: dict) -> None:
        """The drawer's turn: a step of its layout asked for, or (it takes one) its answer taken
        when it came."""
        import select
        import time

        drawer = self.drawer
        if drawer is None:
            return
        if drawer.state == "waits":
            drawer.state = "lays out" if drawer.send(b"L") else "laid out"
            return
        if not select.select([drawer.done], [], [], 0)[0]:
            return
        try:
            answer = os.read(drawer.done, 1)
        except OSError:
            answer = b""  # it is gone: asked no more, its jobs drawn here (plot_drawing._draw_with)
        drawer.state = "waits" if answer == b"d" else "laid out"
        if answer == b"e":
            for i, (name, state) in enumerate(self.made):
                if any(Path(p).name == name for p in drawer.paths) and state == "built":
                    self.made[i] = (name, "laid out")
                    times[f"frame laid out: {name}"] = time.time()

    def _fork_drawer(self, times: dict) -> None:
        """The drawer (:class:`_Drawer`) made, if there are two groups with a PNG frame to lay
        out each; this process keeps the layout of the first group's."""
        import threading
        import time

        specs = self._specs
        if not (hasattr(os, "fork") and threading.active_count() == 1 and min(len(specs), cores()) == 2):
            return
        theirs = {str(spec.path) for spec in specs[1::2]}
        mine = [entry for entry in self._to_draw if str(entry[0].path) not in theirs]
        others = [entry for entry in self._to_draw if str(entry[0].path) in theirs]
        if not mine or not others:
            return
        pipes: list[tuple[int, int]] = []
        try:
            while len(pipes) < 3:  # control, done, answer
                pipes.append(os.pipe())
            pid = os.fork()
        except OSError:  # no drawer ahead: the figures are drawn as before
            for fd in (fd for pair in pipes for fd in pair):
                os.close(fd)
            return
        (ctl_r, ctl_w), (done_r, done_w), (ans_r, ans_w) = pipes
        if pid == 0:  # the drawer: never returns
            code = 1
            try:
                for fd in (ctl_w, done_r, ans_r):
                    os.close(fd)
                null = os.open(os.devnull, os.O_RDWR)
                for fd in self._private:
                    os.dup2(null, fd)
                self._prefork, self._to_draw, self.drawer = False, others, None
                _drawer_main(self, ctl_r, done_w, ans_w)
                code = 0
            finally:
                os._exit(code)
        for fd in (ctl_r, done_w, ans_w):
            os.close(fd)
        self._to_draw = mine
        self.drawer = _Drawer(pid, ctl_w, done_r, ans_r, theirs)
        times["drawer forked"] = time.time()

    def step(self, times: dict) -> None:
        """Build the next frame, or (all built) take the next step of a PNG frame's layout (a piece
        of an Axes, :meth:`cosim.plots.Frame.layout_steps`); ``times``: when each frame was built
        and laid out."""
        import time

        if self._to_build:
            spec = self._to_build.pop(0)
            try:
                frame = spec.build_frame()
            except Exception:  # noqa: BLE001 - only a head start: that figure is drawn from scratch
                frame = None
            if frame is not None:
                self._built[str(spec.path)] = (spec, frame)
                self.made.append((spec.name, "built"))
                times[f"frame built: {spec.name}"] = time.time()
                if Path(spec.path).suffix == ".png":  # an SVG is not drawn by Agg: nothing to lay out ahead
                    self._to_draw.append((spec, frame, None))
            if not self._to_build and self._prefork:
                self._fork_drawer(times)
            return
        drawer = self.drawer
        if drawer is not None and drawer.state == "lays out":  # its answer, if it came
            self._drawer_step(times)
            return
        if drawer is not None and drawer.state == "waits" and (self._drawers_turn or not self._to_draw):
            self._drawers_turn = False  # a step each in turn: the two frames laid out alike
            self._drawer_step(times)
            return
        if not self._to_draw:
            return
        self._drawers_turn = True
        spec, frame, steps = self._to_draw[0]
        try:
            if steps is None:
                steps = frame.layout_steps()
                self._to_draw[0] = (spec, frame, steps)
            steps.pop(0)()
        except Exception:  # noqa: BLE001 - a frame that cannot be laid out is not used
            self._built.pop(str(spec.path), None)
            self.made.remove((spec.name, "built"))
            self._to_draw.pop(0)
            return
        if not steps:
            self._to_draw.pop(0)
            self.made[self.made.index((spec.name, "built"))] = (spec.name, "laid out")
            times[f"frame laid out: {spec.name}"] = time.time()

    def take(self, job: FigureJob):
        """The frame built for ``job``'s figure (used once), or None."""
        spec, frame = self._built.pop(str(job.path), (None, None))
        return frame if spec is not None and spec.same_figure(job) else None


def serve(folder: Path) -> int:
    """The child's main loop (see cosim/plot_worker.py's docstring); returns its exit code."""
    import gc
    import time

    times = {"started": time.time()}
    signal.signal(signal.SIGTERM, _stop_drawing)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the command decides when the drawing stops
    gc.set_threshold(*_GC_THRESHOLD)
    inbox = _Inbox(0)
    answers = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # a library's print goes to stderr, never into the answers
    frames = Frames(prefork=True, private=(0, answers.fileno()))
    try:
        try:
            warm_up()
        except Exception:  # noqa: BLE001 - only a head start: the figures are drawn all the same
            pass
        times["ready"] = time.time()
        while True:
            if frames.pending() and not inbox.waiting():
                fd = frames.wait_fd()
                if fd is not None:  # the drawer's turn: this process waits for its end or the data
                    inbox.wait_with(fd)
                frames.step(times)
                continue
            if frames.seq is not None:  # the frames made ahead, answered before what comes next
                frames.stop()
                pickle.dump((frames.seq, frames.made, times), answers)
                answers.flush()
                frames.seq = None
            message = inbox.get()
            if message is None:
                return 0
            if message[0] == "frames":
                times["frames received"] = time.time()
                frames.expect(message[1], message[2])
                continue
            _kind, seq, path, side_by_side = message
            times["received"] = time.time()
            try:
                with open(path, "rb") as fh:
                    jobs = pickle.load(fh)
                os.unlink(path)
                replies: list | str = draw_all(jobs, side_by_side, frames, times)
            except Exception as exc:  # noqa: BLE001 - answered; the command draws them itself
                replies = f"{type(exc).__name__}: {exc}"
            times["answered"] = time.time()
            pickle.dump((seq, replies, times), answers)
            answers.flush()
            reap()
    finally:
        frames.drop_drawer(kill=True)
        reap()
        shutil.rmtree(folder, ignore_errors=True)


def main() -> None:
    """``python -m cosim.plot_child FOLDER``: :func:`serve`, then the end of the process without
    the interpreter's tear-down of matplotlib's modules (0.1-0.2 s the command would wait for;
    nothing is left unwritten: every answer is flushed, every figure written and closed)."""
    code = serve(Path(sys.argv[1]))
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


if __name__ == "__main__":
    main()
