"""The plot process of ``pneumo run`` (cosim/plot_worker.py): the same files as drawn in this
process, every failure of the child ending with the figures drawn here (or the run's error as
before), nothing left behind when a run is stopped; ``--plots png|svg|none``."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.figure_jobs import FigureError, FigureJob
from cosim.plot_worker import PlotWorker
from cosim.runner import run_to_dir
from cosim.scenario import SCENARIO_DIR, load_scenario, shortened

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent


def _short_toml(tmp_path, extra: str = "") -> Path:
    text = (SCENARIO_DIR / "paper-fig7.toml").read_text().replace("duration = 20.0", "duration = 4.0")
    p = tmp_path / "short.toml"
    p.write_text(text + extra)
    return p


def _processes_naming(text: str) -> list[int]:
    """The live (not zombie) processes whose command line contains ``text``, or that hold a file
    open whose path does (a plot process forked from the command holds its folder open:
    cosim/plot_fork.py)."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state == "Z":
            continue
        if text in cmd or any(text in link for link in _open_files(d)):
            found.append(int(d.name))
    return found


def _open_files(proc: Path) -> list[str]:
    try:
        fds = list((proc / "fd").iterdir())
    except OSError:
        return []
    links = []
    for fd in fds:
        try:
            links.append(os.readlink(fd))
        except OSError:
            pass
    return links


def _job(func: str, folder: Path, name: str) -> FigureJob:
    return FigureJob(f"_plot_helpers:{func}", (folder / name, os.getpid()), folder / name)


@pytest.mark.parametrize("name, side_by_side, fork", [("paper-fig7", True, True), ("paper-fig7", False, False),
                                                     ("paper-fig7", True, False), ("paper-fig3", None, True)])
def test_the_plot_process_writes_the_same_files_as_this_process(tmp_path, child_env, capsys, name, side_by_side,
                                                                 fork):
    """paper-fig7: tracking and estimates, drawn side by side (forks of the child) or one after
    the other; paper-fig3 (lead, offline RLS): tracking, input/output and theta_history (the
    second submission, after the offline analysis). The child a fork of this process or a fresh
    interpreter."""
    from cosim.plot_fork import Forked

    sc = shortened(load_scenario(name), 4.0)
    here = run_to_dir(sc, tmp_path / "here")
    worker = PlotWorker.start(fork=fork)
    assert worker is not None
    assert isinstance(worker._proc, Forked) == fork
    worker.side_by_side = side_by_side
    there = run_to_dir(sc, tmp_path / "there", plotter=worker)
    worker.close()
    assert worker._proc.returncode == 0
    assert "plot process" not in capsys.readouterr().err  # drawn by the child, not by the fallback
    assert here["plots"] == there["plots"] and len(here["plots"]) >= 2
    for f in here["plots"] + ["results.csv"]:
        assert (tmp_path / "here" / f).read_bytes() == (tmp_path / "there" / f).read_bytes(), f
    assert (tmp_path / "there" / "tracking.png").read_bytes().startswith(b"\x89PNG")
    assert not list(child_env.iterdir())  # the job folder is gone


def test_the_plot_process_is_a_fresh_interpreter_when_a_thread_runs(tmp_path, child_env):
    """A fork copies no thread but this one (and the locks the others held): with a thread
    running, the child is started as a fresh interpreter."""
    import threading

    from cosim.plot_fork import can_fork

    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        assert not can_fork()
        worker = PlotWorker.start()
    finally:
        stop.set()
        thread.join()
    assert isinstance(worker._proc, subprocess.Popen)
    assert worker.submit([_job("write", tmp_path, "a.txt")]).result() == ["a.txt"]
    worker.close()
    assert worker._proc.returncode == 0 and (tmp_path / "a.txt").read_text() == "drawn by a child\n"


def test_a_fork_that_fails_starts_a_fresh_interpreter(tmp_path, child_env, monkeypatch):
    def refuse(*a):
        raise OSError(11, "Resource temporarily unavailable")

    monkeypatch.setattr("cosim.plot_fork.fork_plot_process", refuse)
    worker = PlotWorker.start(fork=True)
    assert isinstance(worker._proc, subprocess.Popen)
    assert worker.submit([_job("write", tmp_path, "a.txt")]).result() == ["a.txt"]
    worker.close()
    assert worker._proc.returncode == 0 and (tmp_path / "a.txt").read_text() == "drawn by a child\n"
    assert not list(child_env.iterdir())


def test_a_plot_process_that_cannot_start_leaves_the_drawing_here(tmp_path, child_env, monkeypatch):
    from pneumo_cli.cli import main

    def refuse(*a, **k):
        raise OSError(11, "Resource temporarily unavailable")

    monkeypatch.setattr("cosim.plot_worker.subprocess.Popen", refuse)
    monkeypatch.setattr("cosim.plot_fork.fork_plot_process", refuse)
    assert PlotWorker.start() is None
    assert not list(child_env.iterdir())
    assert main(["run", str(_short_toml(tmp_path)), "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["plots"] == ["tracking.png", "estimates.png"]
    assert all((tmp_path / "o" / f).stat().st_size > 1000 for f in summary["plots"])


def test_a_plot_process_that_died_has_the_figures_drawn_here(tmp_path, child_env, capsys):
    sc = shortened(load_scenario("paper-fig7"), 4.0)
    worker = PlotWorker.start()
    worker._proc.kill()
    worker._proc.wait()
    summary = run_to_dir(sc, tmp_path / "o", plotter=worker)
    worker.close()
    assert summary["plots"] == ["tracking.png", "estimates.png"]
    assert (tmp_path / "o" / "tracking.png").stat().st_size > 1000
    err = capsys.readouterr().err
    assert "the plot process failed: it was killed by signal 9; drawing the figures in this process" in err
    assert not list(child_env.iterdir())


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_a_figure_that_ends_its_drawing_process_is_drawn_here(tmp_path, child_env, capsys, n_jobs):
    """One job: the child itself ends; two: (on two cores) the fork drawing the second one ends,
    the child answers for the first."""
    worker = PlotWorker.start()
    worker.side_by_side = True
    jobs = [_job("write", tmp_path, "a.txt"), _job("die_in_child", tmp_path, "b.txt")][-n_jobs:]
    assert worker.submit(jobs).result() == [j.name for j in jobs]
    worker.close()
    assert (tmp_path / "b.txt").read_text() == "drawn by the test\n"
    if n_jobs == 2 and len(os.sched_getaffinity(0)) >= 2:
        assert (tmp_path / "a.txt").read_text() == "drawn by a child\n"
    assert "exit code 7" in capsys.readouterr().err
    assert not _processes_naming(str(child_env))


def test_a_figure_that_fails_in_the_child_is_drawn_here(tmp_path, child_env, capsys):
    worker = PlotWorker.start()
    jobs = [_job("fail_in_child", tmp_path, "a.txt"), _job("write", tmp_path, "b.txt")]
    assert worker.submit(jobs).result() == ["a.txt", "b.txt"]
    # the child goes on drawing after a failed figure
    assert worker.submit([_job("write", tmp_path, "c.txt")]).result() == ["c.txt"]
    worker.close()
    assert worker._proc.returncode == 0
    assert (tmp_path / "a.txt").read_text() == "drawn by the test\n"
    assert (tmp_path / "b.txt").read_text() == (tmp_path / "c.txt").read_text() == "drawn by a child\n"
    err = capsys.readouterr().err
    assert "did not draw a.txt (RuntimeError: no ink in the child)" in err and "b.txt" not in err


def test_a_figure_that_fails_everywhere_is_the_run_s_error_with_the_results_kept(tmp_path, child_env, monkeypatch,
                                                                                  capsys):
    import cosim.runner
    from pneumo_cli.cli import main

    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path / "cache"))  # the crash log
    monkeypatch.setattr(cosim.runner, "run_figures", lambda run, out, fmt: [_job("always_fail", out, "tracking.png")])
    out = tmp_path / "o"
    assert main(["run", str(_short_toml(tmp_path)), "--out", str(out), "--no-progress"]) == 1
    line = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("pneumo run:")]
    assert len(line) == 1 and "the figure tracking.png could not be drawn: RuntimeError: no ink anywhere" in line[0]
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"
    assert len((out / "results.csv").read_text().splitlines()) > 100
    assert not [p for p in out.iterdir() if p.suffix == ".tmp"]
    assert not _processes_naming(str(child_env)) and not list(child_env.iterdir())


def test_the_api_draws_here_and_names_a_failed_figure(tmp_path, monkeypatch):
    import cosim.runner

    monkeypatch.setattr(cosim.runner, "run_figures", lambda run, out, fmt: [_job("always_fail", out, "tracking.png")])
    with pytest.raises(FigureError, match="tracking.png could not be drawn: RuntimeError: no ink anywhere"):
        run_to_dir(shortened(load_scenario("paper-fig7"), 2.0), tmp_path / "o")
    assert (tmp_path / "o" / "results.csv").exists()


def test_abort_stops_the_drawing_and_leaves_nothing(tmp_path, child_env):
    worker = PlotWorker.start()
    pending = worker.submit([_job("slow", tmp_path, "a.txt"), _job("slow", tmp_path, "b.txt")])
    t0 = time.time()
    while list(child_env.glob("pneumo-plots-*/*.pickle")) and time.time() - t0 < 60:
        time.sleep(0.05)  # the child has taken the job once its file is gone
    time.sleep(0.3)
    pid = worker._proc.pid
    worker.abort()
    assert worker._proc.returncode is not None  # waited for: no zombie
    assert not _processes_naming(str(child_env))  # nor its fork
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    assert not list(child_env.iterdir()) and not list(tmp_path.glob("*.txt*")) and not list(tmp_path.glob(".*"))
    with pytest.raises(RuntimeError, match="stopped"):
        pending.result()


def test_an_error_in_the_run_stops_the_plot_process_with_the_results_kept(tmp_path, child_env, monkeypatch):
    import cosim.runner

    def interrupted(run):
        time.sleep(0.5)  # the child is drawing
        raise KeyboardInterrupt

    monkeypatch.setattr(cosim.runner, "offline_analysis", interrupted)
    worker = PlotWorker.start()
    with pytest.raises(KeyboardInterrupt):
        run_to_dir(shortened(load_scenario("paper-fig7"), 4.0), tmp_path / "o", plotter=worker)
    assert worker.aborted and worker._proc.returncode is not None
    assert (tmp_path / "o" / "results.csv").exists()
    assert not [p.name for p in (tmp_path / "o").iterdir() if p.name.endswith(".tmp")]
    assert not _processes_naming(str(child_env)) and not list(child_env.iterdir())


def test_ctrl_c_in_pneumo_run_stops_the_plot_process(tmp_path):
    sc = tmp_path / "long.toml"
    sc.write_text('name = "long"\nduration = 2000.0\n[rates]\nfine_ratio = 10000\n[controller]\nkind = "lead"\n')
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp), PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "pneumo_cli.cli", "run", str(sc), "--out", str(tmp_path / "out"),
                          "--no-progress"], cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        t0 = time.time()
        while time.time() - t0 < 60 and not (list(tmp_path.glob(".out.partial-*/fmu.log"))
                                             and _processes_naming(str(tmp))):
            time.sleep(0.1)
        assert _processes_naming(str(tmp)), "the plot process did not start"
        time.sleep(1.0)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
    finally:
        p.kill()
    assert p.returncode == 130, err
    assert not _processes_naming(str(tmp)) and not list(tmp.iterdir())
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["status"] == "interrupted"


def test_pneumo_run_waits_for_its_plot_process(tmp_path, child_env, monkeypatch):
    from pneumo_cli.cli import main

    started = []
    start = PlotWorker.start.__func__

    def recording(cls):
        started.append(start(cls))
        return started[-1]

    monkeypatch.setattr(PlotWorker, "start", classmethod(recording))
    assert main(["run", str(_short_toml(tmp_path)), "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    assert len(started) == 1 and started[0]._proc.returncode == 0 and not started[0].aborted
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["plots"] == ["tracking.png", "estimates.png"]


def test_plots_svg_writes_svg_files_the_same_each_time(tmp_path):
    from pneumo_cli.cli import main

    sc = _short_toml(tmp_path)
    for out in ("a", "b"):
        assert main(["run", str(sc), "--out", str(tmp_path / out), "--no-progress", "--plots", "svg"]) == 0
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["plots"] == ["tracking.svg", "estimates.svg"]
    assert not list((tmp_path / "a").glob("*.png"))
    for f in summary["plots"]:
        text = (tmp_path / "a" / f).read_bytes()
        assert text.startswith(b"<?xml") and b"<svg" in text
        assert text == (tmp_path / "b" / f).read_bytes()  # no date, no random ids


@pytest.mark.parametrize("how", ["--plots none", "outputs.plots = false"])
def test_no_figures(tmp_path, monkeypatch, how):
    from pneumo_cli.cli import main

    started = []
    monkeypatch.setattr(PlotWorker, "start", classmethod(lambda cls: started.append(1)))
    if how == "--plots none":
        argv = [str(_short_toml(tmp_path)), "--plots", "none"]
    else:
        argv = [str(_short_toml(tmp_path, "\n[outputs]\nplots = false\n")), "--plots", "svg"]
    assert main(["run", *argv, "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    files = {p.name for p in (tmp_path / "o").iterdir()}
    assert not {f for f in files if f.endswith((".png", ".svg"))}
    assert "plots" not in json.loads((tmp_path / "o" / "summary.json").read_text())
    assert started == ([] if how == "--plots none" else [1])


def test_a_cosim_folder_in_the_current_folder_does_not_break_the_plot_process(tmp_path):
    """The child runs ``python -m`` with PYTHONSAFEPATH: the user's folder is not first on its path
    (the command itself, the ``pneumo`` script, never has it there; ``-P`` here does the same)."""
    (tmp_path / "cosim").mkdir()
    (tmp_path / "cosim" / "__init__.py").write_text("raise ImportError('a user folder named cosim')\n")
    sc = _short_toml(tmp_path)
    r = subprocess.run([sys.executable, "-P", "-m", "pneumo_cli.cli", "run", str(sc), "--out", "o", "--no-progress"],
                       cwd=tmp_path, env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert "plot process" not in r.stderr
    assert (tmp_path / "o" / "tracking.png").stat().st_size > 1000


def test_plot_process_skips_matplotlib_property_tables():
    """In a process that only draws (the plot process's warm-up), the Artist classes' ``set()``
    property tables are empty; where matplotlib's artists exist already nothing is changed."""
    code = ("import sys\n"
            "from cosim.plot_child import no_property_tables, warm_up\n"
            "warm_up()\n"
            "import matplotlib.lines, matplotlib.artist\n"
            "assert matplotlib.artist.kwdoc(matplotlib.lines.Line2D) == ''\n"
            "assert 'Properties:' not in (matplotlib.lines.Line2D.set.__doc__ or '')\n"
            "import inspect\n"
            "assert 'linewidth' not in inspect.signature(matplotlib.lines.Line2D.set).parameters\n"
            "line = matplotlib.lines.Line2D([0, 1], [0, 1])\n"
            "line.set(linewidth=3.5, color='r', ls='--')  # set() takes every keyword, aliases too\n"
            "assert line.get_linewidth() == 3.5 and line.get_linestyle() == '--'\n"
            "assert no_property_tables() is False  # the artists exist now: left as they are\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    import matplotlib.lines

    from cosim.plot_child import no_property_tables

    assert no_property_tables() is False  # this test process has its artists: untouched
    assert "Properties:" in matplotlib.lines.Line2D.set.__doc__
    import inspect

    assert "linewidth" in inspect.signature(matplotlib.lines.Line2D.set).parameters


def test_a_drawing_fork_s_answer_is_taken_before_its_end(tmp_path):
    """The answer of a fork that draws side by side is read at the end of its pipe, which it
    closes itself once it has written: the answer does not wait for the fork's end (the kernel
    freeing its memory), which plot_drawing.reap waits for once the command has its answer. Here
    the fork, having answered, waits for the test before it ends."""
    import pickle
    import select

    import cosim.plot_drawing as plot_drawing

    hold_r, hold_w = os.pipe()
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # stands for _fork_drawing's fork: answers, closes its pipe, ends later
        try:
            os.close(r)
            os.write(w, pickle.dumps([("a.png", None, 1.0)]))
            os.close(w)
            select.select([hold_r], [], [], 10)  # ends at last by itself: a wait for its end fails, not hangs
        finally:
            os._exit(0)
    os.close(w)
    try:
        assert plot_drawing._collect(pid, r, []) == [("a.png", None, 1.0)]
        assert os.waitpid(pid, os.WNOHANG) == (0, 0)  # answered, not ended
        assert plot_drawing._ending == [pid]
    finally:
        os.write(hold_w, b"x")
        plot_drawing.reap()
    assert plot_drawing._ending == []
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)  # reaped


def test_await_end_wakes_at_the_child_s_end_and_not_before(tmp_path):
    from cosim.plot_fork import await_end

    hold_r, hold_w = os.pipe()
    pid = os.fork()
    if pid == 0:
        try:
            os.read(hold_r, 1)
        finally:
            os._exit(3)
    try:
        await_end(pid, 0.01)  # its timeout passes: the child still runs
        assert os.waitpid(pid, os.WNOHANG) == (0, 0)
        os.write(hold_w, b"x")
        await_end(pid, 60)
        got, status = os.waitpid(pid, os.WNOHANG)  # ended: no wait left
    finally:
        os.close(hold_w)
    assert got == pid and os.waitstatus_to_exitcode(status) == 3


def test_the_figures_of_one_run_carry_its_columns_once():
    """Handed to the plot process, the figures drawn from one recorder hold one copy of its
    columns, which their pickle holds once (half the bytes of a copy each)."""
    import pickle

    import numpy as np

    from cosim.figure_jobs import Columns
    from cosim.master import Master
    from cosim.plot_worker import _portable, _portable_jobs
    from cosim.result_files import run_figures

    run = Master(shortened(load_scenario("paper-fig7"), 2.0)).setup().run()
    jobs = run_figures(run, Path("unused"), "png")
    assert len(jobs) == 2 and jobs[0].args[0] is jobs[1].args[0]
    portable = _portable_jobs(jobs)
    back = pickle.loads(pickle.dumps(portable, protocol=pickle.HIGHEST_PROTOCOL))
    assert isinstance(back[0].args[0], Columns) and back[0].args[0] is back[1].args[0]
    for name in run.recorder.names:
        assert np.array_equal(back[1].args[0].column(name), run.recorder.column(name)), name
    assert [j.args[1:] for j in back] == [j.args[1:] for j in jobs] and [j.path for j in back] == [j.path for j in jobs]
    each = [FigureJob(j.func, tuple(_portable(a) for a in j.args), j.path, j.kwargs) for j in jobs]
    assert len(pickle.dumps(portable, protocol=pickle.HIGHEST_PROTOCOL)) < 0.6 * len(
        pickle.dumps(each, protocol=pickle.HIGHEST_PROTOCOL))


@pytest.mark.parametrize("drawer_state, free", [("R", True), ("S", False), (None, False)])
def test_a_core_is_free_when_only_the_plot_process_s_own_drawer_runs(monkeypatch, drawer_state, free):
    """Two cores, two processes runnable (this one and another): the other is the plot process's
    drawer taking its step of the layout (its child: ours), or (the drawer waits, or there is
    none) some other work."""
    import builtins
    import io

    import cosim.plot_worker as plot_worker

    files = {"/proc/loadavg": "1.00 1.00 1.00 2/300 4242\n", "/proc/10/stat": "10 (python) S 1 10 10\n",
             "/proc/10/task/10/children": "11 " if drawer_state else ""}
    if drawer_state:
        files["/proc/11/stat"] = f"11 (python) {drawer_state} 10 10 10\n"
    real_open = builtins.open

    def fake_open(path, *args, **kwargs):
        if str(path).startswith("/proc/"):
            if str(path) not in files:
                raise FileNotFoundError(path)
            return io.StringIO(files[str(path)])
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(plot_worker, "cores", lambda: 2)
    monkeypatch.setattr(builtins, "open", fake_open)
    assert plot_worker._core_free(10) is free
