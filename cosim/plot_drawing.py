"""How the plot process draws a submission of figures (:func:`draw_all`): in this process, or
side by side in forks of it, one group of the figures each (one group per core), whose answers
(file name, error or None, clock when written) come back on pipes; on two cores, the second
group drawn by the fork made ahead of the data (:class:`_Drawer`, made by
:meth:`cosim.plot_child.Frames.step`).
"""
from __future__ import annotations

import os
import pickle
import signal
from typing import TYPE_CHECKING

from .figure_jobs import FigureJob

if TYPE_CHECKING:
    from .plot_child import Frames


def _draw_each(jobs: list[tuple[FigureJob, object]]) -> list:
    """Each job drawn (into its frame, if not None): (name, error or None, clock when done)."""
    import time

    out: list[tuple[str, str | None, float]] = []
    for job, frame in jobs:
        try:
            job.draw(frame)
            out.append((job.name, None, time.time()))
        except Exception as exc:  # noqa: BLE001 - reported; the command draws it again itself
            out.append((job.name, f"{type(exc).__name__}: {exc}", time.time()))
    return out


def cores() -> int:
    """Cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _fork_drawing(jobs: list[tuple[FigureJob, object]]) -> tuple[int, int]:
    """A fork of this process drawing ``jobs``: (pid, read end of the pipe of its answers)."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the fork: draw, answer, end without this process's clean-up
        code = 1
        try:
            os.close(r)
            data = pickle.dumps(_draw_each(jobs))
            view = memoryview(data)
            while view:
                view = view[os.write(w, view):]
            # the answer's end now: at os._exit the pipe would close only after the kernel has
            # freed this process's memory, which the answer need not wait for
            os.close(w)
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    return pid, r


#: the drawing forks that answered and are ending, waited for (:func:`reap`) once the command has
#: its answer: a fork's end (the kernel freeing its memory, 2-4 ms) is not the command's to wait for
_ending: list[int] = []


def reap() -> None:
    """Wait for the drawing forks that answered (:data:`_ending`)."""
    while _ending:
        try:
            os.waitpid(_ending.pop(), 0)
        except ChildProcessError:
            pass


def _collect(pid: int, r: int, jobs: list[tuple[FigureJob, object]]) -> list:
    """The answer of the fork ``pid`` drawing ``jobs`` (read end ``r`` of its pipe)."""
    chunks = []
    try:
        while True:
            chunk = os.read(r, 1 << 16)
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        os.close(r)
    try:
        answer = pickle.loads(b"".join(chunks))
    except Exception:  # noqa: BLE001 - the fork died before it answered
        _, status = os.waitpid(pid, 0)
        how = (f"killed by signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status)
               else f"exit code {os.WEXITSTATUS(status)}")
        return [(job.name, f"its drawing process ended ({how})") for job, _frame in jobs]
    _ending.append(pid)
    return answer


def draw_all(jobs: list[FigureJob], side_by_side: bool = True, frames: Frames | None = None,
             times: dict | None = None) -> list:
    """Every job drawn (into its frame of ``frames`` when there is one), with ``side_by_side`` in
    groups side by side (one per core, forks of this process, which inherit the frames), answers
    in the order of ``jobs``; ``times``: "frame taken: NAME" marked there for each frame given."""
    import threading
    import time

    drawer = frames.claim_drawer() if frames is not None else None
    framed = [(job, frames.take(job) if frames is not None else None) for job in jobs]
    for job, frame in framed:
        if frame is not None and times is not None:
            times[f"frame taken: {job.name}"] = time.time()
    if drawer is not None:
        if min(len(jobs), cores()) == 2:
            answers = _draw_with(drawer, framed, side_by_side)
            return _in_order(answers, 2, len(jobs), times)
        drawer.end()
    forkable = side_by_side and hasattr(os, "fork") and threading.active_count() == 1
    k = min(len(jobs), cores()) if forkable else 1
    groups = [framed[i::k] for i in range(k)]
    forks: list[tuple[int, int, list[tuple[FigureJob, object]]]] = []
    try:
        for group in groups[1:]:
            forks.append((*_fork_drawing(group), group))
        answers = [_draw_each(groups[0])]
        while forks:
            pid, r, group = forks[0]
            answers.append(_collect(pid, r, group))
            forks.pop(0)
    finally:
        for pid, r, _group in forks:  # stopped (SIGTERM): the forks stop too
            try:
                os.kill(pid, signal.SIGTERM)
                os.waitpid(pid, 0)
                os.close(r)
            except OSError:
                pass
    return _in_order(answers, k, len(jobs), times)


def _in_order(answers: list, k: int, n: int, times: dict | None) -> list:
    """The answers of the ``k`` groups (``framed[i::k]``) in the order of the ``n`` jobs."""
    out: list = [None] * n
    for i, group_answers in enumerate(answers):
        for j, answer in enumerate(group_answers):
            out[i + j * k] = answer[:2]
            if times is not None and len(answer) > 2:
                times[f"written: {answer[0]}"] = answer[2]
    return out


def _draw_with(drawer: _Drawer, framed: list[tuple[FigureJob, object]], side_by_side: bool) -> list:
    """The two groups' answers: the first group drawn here, the second by ``drawer`` (into its
    frames), side by side or (``side_by_side`` False: no core free) after the first; by this
    process too if the drawer is gone."""
    mine, theirs = framed[0::2], framed[1::2]
    payload = pickle.dumps([job for job, _frame in theirs], protocol=pickle.HIGHEST_PROTOCOL)
    message = b"G" + len(payload).to_bytes(8, "little") + payload
    sent = side_by_side and drawer.send(message)
    try:
        answers = [_draw_each(mine)]
        sent = sent or (not side_by_side and drawer.send(message))
        answers.append(_collect(drawer.pid, drawer.answer, theirs) if sent else _draw_each(theirs))
    except BaseException:  # stopped (SIGTERM): the drawer stops too
        drawer.end(kill=True)
        raise
    for fd in (drawer.ctl, drawer.done) + (() if sent else (drawer.answer,)):
        os.close(fd)
    if not sent:
        _ending.append(drawer.pid)  # it ends at the EOF on its control pipe
    return answers


class _Drawer:
    """The second drawing process made ahead (:class:`cosim.plot_child.Frames` with ``prefork``):
    a fork of the plot process once the frames are built, holding them, which lays out the frames
    of the second group (the figures at odd places, :func:`draw_all`'s groups on two cores), a step at a time
    in turns with the plot process (each waits while the other takes its step: never a third busy
    process beside the command), and draws them when it is sent their jobs. Why ahead: the pages
    the two processes share after a fork are copied as either writes to them (copy on write);
    forked at the data, paper-fig7's side-by-side draw took ~4300 page faults in the plot process
    (1300 drawing alone, ~5.7 us each); forked before the layout, the layout takes about half of
    them (2200-2600 left after the data): the plot process's CPU after the data, its figure drawn
    beside the drawer's, 127-140 -> 119-131 ms (both laid out ahead), 135-142 -> 121-134 ms (the
    data 0.1 s after the frames were built, neither laid out by then); and the fork itself
    (2.3-2.6 ms) is made before the data.

    Messages on ``ctl``: ``b"L"``: one step of the layout (answered on ``done``: ``b"d"``, more
    to do, or ``b"e"``, laid out); ``b"G"`` + length (8 bytes, little endian) + the pickled jobs:
    draw them (answered as a fork of :func:`_fork_drawing` answers, on ``answer``); EOF: end."""

    def __init__(self, pid: int, ctl: int, done: int, answer: int, paths: set[str]):
        self.pid, self.ctl, self.done, self.answer, self.paths = pid, ctl, done, answer, paths
        #: "waits" (for its turn), "lays out", "laid out"
        self.state = "waits"

    def send(self, data: bytes) -> bool:
        """``data`` written on its control pipe; False if it is gone."""
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(self.ctl, view):]
            return True
        except OSError:
            return False

    def end(self, kill: bool = False) -> None:
        """No jobs for it: it ends (EOF on its control pipe; ``kill``: SIGTERM, when it may be
        drawing); waited for later (:func:`reap`)."""
        if kill:
            try:
                os.kill(self.pid, signal.SIGTERM)
            except OSError:
                pass
        for fd in (self.ctl, self.done, self.answer):
            try:
                os.close(fd)
            except OSError:
                pass
        _ending.append(self.pid)


def _read_exact(fd: int, n: int) -> bytes:
    out = b""
    while len(out) < n:
        chunk = os.read(fd, n - len(out))
        if not chunk:
            break
        out += chunk
    return out


def _drawer_main(frames: Frames, ctl: int, done: int, answer: int) -> None:
    """The drawer's life (:class:`_Drawer`): its turns of the layout, then its jobs."""
    kind = _read_exact(ctl, 1)
    while kind == b"L":  # one step of its frames' layout, answered: more to do ("d") or done ("e")
        if frames._to_draw:
            frames.step({})
        os.write(done, b"d" if frames._to_draw else b"e")
        kind = _read_exact(ctl, 1)
    if kind != b"G":
        return
    jobs = pickle.loads(_read_exact(ctl, int.from_bytes(_read_exact(ctl, 8), "little")))
    data = pickle.dumps(_draw_each([(job, frames.take(job)) for job in jobs]))
    view = memoryview(data)
    while view:
        view = view[os.write(answer, view):]
    os.close(answer)  # the answer's end now, not at the end of this process (see _fork_drawing)
