"""Figures built ahead of their data (cosim.plots.Frame; what the plot process of ``pneumo run``
makes while the command simulates): a figure saved from its frame filled with the run's data is
the same file, byte for byte, as the one drawn from scratch in one process (the Python API's
path); a frame the data do not fit (the run ended before the switch time) is not used."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from cosim.figure_jobs import Columns, FigureJob
from cosim.master import Master
from cosim.plot_worker import PlotWorker
from cosim.result_files import planned_figures, run_figures
from cosim.runner import run_to_dir
from cosim.scenario import load_scenario, shortened

TESTS = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def runs():
    """Short runs (4 s): RLS order 2 (paper-fig7), lead only with the input/output figure
    (paper-fig3), order 3 (paper-order3)."""
    import warnings

    out = {}
    for name in ("paper-fig7", "paper-fig3", "paper-order3"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # paper-fig3's 50 Hz reference component
            sc = shortened(load_scenario(name), 4.0)
        out[name] = (sc, Master(sc).setup().run())
    # a run that faults early: paper-fig7 (20 s planned, switch at 5 s) ended at its 6th row by a
    # plant output past its limit (the chamber pressure passes 4.95 bar at once)
    fig7 = load_scenario("paper-fig7")
    sc = fig7.model_copy(update={"plant": fig7.plant.model_copy(update={"output_limit": 4.95e5})})
    out["fault-early"] = (sc, Master(sc).setup().run())
    assert out["fault-early"][1].status == "fault" and 2 <= out["fault-early"][1].recorder.n < 100
    return out


def _fresh_and_framed(sc, run, folder: Path, fmt: str, predraw: bool, planned=None):
    """Each figure of ``run`` drawn from scratch, then into the frame built from ``planned``
    (default: the scenario's planned figures): [(name, fresh bytes, framed bytes, frame used)]."""
    folder.mkdir(parents=True, exist_ok=True)
    jobs = run_figures(run, folder, fmt)
    specs = planned if planned is not None else planned_figures(sc, folder, fmt)
    assert [s.path for s in specs] == [j.path for j in jobs]
    out = []
    for spec, job in zip(specs, jobs):
        assert spec.same_figure(job)
        job.draw()
        fresh = Path(job.path).read_bytes()
        Path(job.path).unlink()
        frame = spec.build_frame()
        if predraw:
            frame.lay_out()
        used = []
        fill = frame.fill
        frame.fill = lambda rec: used.append(fill(rec)) or used[-1]  # noqa: B023 - called at once
        FigureJob(job.func, (Columns.of(job.args[0]),) + job.args[1:], job.path, job.kwargs).draw(frame)
        out.append((job.name, fresh, Path(job.path).read_bytes(), used[0] is not None))
    return out


@pytest.mark.parametrize("name, fmt, predraw", [
    ("paper-fig7", "png", True), ("paper-fig7", "png", False), ("paper-fig7", "svg", False),
    ("paper-fig3", "png", True), ("paper-fig3", "svg", False), ("paper-order3", "png", True)])
def test_a_figure_filled_into_its_frame_is_the_same_file(tmp_path, runs, name, fmt, predraw):
    sc, run = runs[name]
    figures = _fresh_and_framed(sc, run, tmp_path, fmt, predraw)
    expected = {"paper-fig3": ["tracking", "input_output"]}.get(name, ["tracking", "estimates"])
    assert [f[0] for f in figures] == [f"{n}.{fmt}" for n in expected]
    for fig_name, fresh, framed, used in figures:
        assert used, f"{fig_name}: the frame was not used"
        assert framed == fresh, fig_name
        assert len(fresh) > 1000


def test_a_frame_of_another_length_and_duration_is_used_and_gives_the_same_file(tmp_path, runs):
    """The placeholders (1821 rows over 20 s) are not the data's (4 s): the limits follow the data."""
    sc, run = runs["paper-fig7"]
    long = planned_figures(load_scenario("paper-fig7"), tmp_path, "png")
    assert long[0].args[0].n > 1000 and long[0].args[0].t_end == 20.0
    # with the switch at 2 s it shows both in the 20 s frame and in the 4 s of data
    sc_switch = sc.model_copy(update={"controller": sc.controller.model_copy(update={"switch_time": 2.0})})
    run2 = Master(sc_switch).setup().run()
    long2 = planned_figures(shortened(sc_switch, 20.0), tmp_path, "png")
    for fig_name, fresh, framed, used in _fresh_and_framed(sc_switch, run2, tmp_path, "png", True, long2):
        assert used and framed == fresh, fig_name


def test_a_run_that_ends_before_the_switch_draws_its_figures_from_scratch(tmp_path, runs):
    """What a run that faults early records: fewer rows than planned, none after the switch time
    (5 s): the frames (switch line, its legend entry) do not fit and are not used."""
    sc, run = runs["paper-fig7"]
    rec = run.recorder
    keep = int(rec.n * 0.4)  # 1.6 s of the 4 s: before the switch at 5 s anyway; the frame plans 20 s
    short = Columns({name: rec.column(name)[:keep] for name in rec.names})
    planned = planned_figures(load_scenario("paper-fig7"), tmp_path, "png")
    for spec in planned:
        frame = spec.build_frame()
        frame.lay_out()
        assert frame.fill(short) is None
        job = FigureJob(spec.func, (short,) + spec.args[1:], spec.path, spec.kwargs)
        job.draw(frame)  # the frame is refused: drawn from scratch
        framed = Path(job.path).read_bytes()
        job.draw()
        assert framed == Path(job.path).read_bytes() and len(framed) > 1000


def test_a_run_that_faults_early_refuses_its_frames(tmp_path, runs):
    sc, run = runs["fault-early"]
    figures = _fresh_and_framed(sc, run, tmp_path, "png", True)
    assert [f[0] for f in figures] == ["tracking.png", "estimates.png"]
    for fig_name, fresh, framed, used in figures:
        assert not used and framed == fresh and len(fresh) > 1000, fig_name


def test_a_frame_of_another_figure_is_not_taken(tmp_path, runs):
    """A job whose figure differs from its frame but for the data (another title, another
    estimator order) is drawn from scratch: the plot process gives it no frame."""
    from cosim.plot_child import Frames

    sc, run = runs["paper-fig7"]
    specs = planned_figures(sc, tmp_path, "png")
    jobs = run_figures(run, tmp_path, "png")
    frames = Frames()
    frames.expect(1, specs)
    while frames.pending():
        frames.step({})
    assert frames.made == [("tracking.png", "laid out"), ("estimates.png", "laid out")]
    other = FigureJob(jobs[1].func, (jobs[1].args[0], jobs[1].args[1], 3) + jobs[1].args[3:], jobs[1].path)
    assert frames.take(other) is None  # order 3, not 2
    assert frames.take(jobs[0]) is not None and frames.take(jobs[0]) is None  # used once


@pytest.mark.parametrize("name, fmt, side_by_side", [("paper-fig7", "png", True), ("paper-fig7", "svg", False),
                                                     ("paper-order3", "png", False), ("paper-fig3", "png", True),
                                                     ("fault-early", "png", True)])
def test_the_plot_process_fills_its_frames_and_writes_the_same_files(tmp_path, child_env, capsys, runs, name, fmt,
                                                                      side_by_side):
    """The run's frames made (the run waits for them here, so that they are all made), taken by
    the figures, and the files the same as the Python API draws."""
    sc, _run = runs[name]
    here = run_to_dir(sc, tmp_path / "here", fmt=fmt)
    worker = PlotWorker.start()
    assert worker is not None
    worker.side_by_side = side_by_side
    made = []
    prepare = worker.prepare
    worker.prepare = lambda frames: made.append(worker.frames_made(prepare(frames)))
    there = run_to_dir(sc, tmp_path / "there", fmt=fmt, plotter=worker)
    worker.close()
    assert worker._proc.returncode == 0
    assert "plot process" not in capsys.readouterr().err
    figures = [f for f in here["plots"] if not f.startswith("theta_history")]
    state = "laid out" if fmt == "png" else "built"
    assert made == [[(f, state) for f in figures]]
    marks = worker.times[-1]
    assert all(f"frame taken: {f}" in marks for f in figures)  # a fault's frames are taken, then refused
    assert here["plots"] == there["plots"] and here["status"] == there["status"]
    for f in here["plots"]:
        assert (tmp_path / "here" / f).read_bytes() == (tmp_path / "there" / f).read_bytes(), f
    assert not list(child_env.iterdir())


def _drawn_from_scratch(run, folder: Path, keep: bool = True):
    """``run``'s PNG figures as jobs, and the bytes of each drawn from scratch here (the files
    removed again unless ``keep``)."""
    jobs = run_figures(run, folder, "png")
    fresh = []
    for job in jobs:
        job.draw()
        fresh.append(Path(job.path).read_bytes())
        if not keep:
            Path(job.path).unlink()
    return jobs, fresh


def test_a_frame_stopped_part_way_through_its_layout_is_used_and_gives_the_same_file(tmp_path, runs):
    """The data came after the frames were built and one step of the first's layout: every frame
    is used as it is, and the files are those drawn from scratch."""
    from cosim.plot_child import Frames

    sc, run = runs["paper-fig7"]
    jobs, fresh = _drawn_from_scratch(run, tmp_path)
    frames = Frames()
    frames.expect(1, planned_figures(sc, tmp_path, "png"))
    for _ in range(3):  # two frames built, one step of the first's layout
        frames.step({})
    assert frames.made == [("tracking.png", "built"), ("estimates.png", "built")] and frames.pending()
    frames.stop()
    assert not frames.pending()
    for job, before in zip(jobs, fresh):
        frame = frames.take(job)
        assert frame is not None
        job.draw(frame)
        assert Path(job.path).read_bytes() == before, job.name


def test_a_frame_stopped_after_any_step_of_its_layout_gives_the_same_file(tmp_path, runs):
    """Frame.layout_steps cuts each Axes' tight bounding box into pieces (x axis, y axis, the
    rest), so that the plot process takes the data sooner: stopped after any piece, or laid out
    whole as ``Axes.get_tightbbox`` does it, the frame gives the file drawn from scratch."""
    from cosim.plots import SAVE_DPI

    sc, run = runs["paper-fig7"]
    jobs = run_figures(run, tmp_path, "png")
    specs = planned_figures(sc, tmp_path, "png")
    for spec, job in zip(specs, jobs):
        job.draw()
        fresh = Path(job.path).read_bytes()
        n_axes = len(spec.build_frame().fig.axes)
        n = len(spec.build_frame().layout_steps())
        assert n == 3 * n_axes, job.name  # finer than one step per Axes
        whole = spec.build_frame()
        whole.fig.set_dpi(SAVE_DPI)
        for ax in whole.fig.axes:  # the layout as it was, one step per Axes
            ax.get_tightbbox()
        stopped = []
        for k in range(n + 1):
            frame = spec.build_frame()
            for step in frame.layout_steps()[:k]:
                step()
            stopped.append(frame)
        for i, frame in enumerate([whole, *stopped]):
            Path(job.path).unlink()
            used = []
            fill = frame.fill
            frame.fill = lambda rec: used.append(fill(rec)) or used[-1]  # noqa: B023 - called at once
            job.draw(frame)
            what = (job.name, "whole" if i == 0 else f"after {i - 1} steps")
            assert used and used[0] is not None, what  # the frame, not a figure from scratch
            assert Path(job.path).read_bytes() == fresh, what


def _made_with_a_drawer(sc, folder: Path):
    """The frames of ``sc``'s figures made as the plot process makes them (cosim.plot_child.serve's
    loop): a drawer forked once they are built, the layout in turns."""
    import select

    from cosim.plot_child import Frames

    frames = Frames(prefork=True)
    frames.expect(1, planned_figures(sc, folder, "png"))
    while frames.pending():
        fd = frames.wait_fd()
        if fd is not None:
            select.select([fd], [], [], 60)
        frames.step({})
    return frames


def _in_fork(test, *args) -> None:
    """``test(*args)`` in a fork of this process, its failure (traceback) this test's: the plot
    process forks its drawer only while it is single-threaded, which a pytest-xdist worker (its
    execnet threads) is not; a fork has the forking thread alone."""
    import traceback

    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            os.close(r)
            test(*args)
            code = 0
        except BaseException:  # noqa: BLE001 - reported to the parent, whatever it is
            os.write(w, traceback.format_exc().encode()[-20000:])
        finally:
            os._exit(code)
    os.close(w)
    with os.fdopen(r, "rb") as f:
        report = f.read().decode(errors="replace")
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, report or f"the fork ended with status {status}"


@pytest.mark.skipif(not hasattr(os, "fork"), reason="the drawer made ahead is a fork")
@pytest.mark.parametrize("how", ["side by side", "one after the other", "drawer gone"])
def test_a_drawer_made_ahead_lays_out_and_draws_its_frames_into_the_same_files(tmp_path, runs, how):
    """The second figure's frame laid out and drawn by the drawer forked ahead (plot_drawing._Drawer),
    the first's by this process: the same files as drawn from scratch; with no core free (one
    after the other), and with the drawer gone before the data (drawn here), too."""
    from cosim.plot_drawing import cores

    if cores() < 2:
        pytest.skip("the drawer is made ahead on two cores or more")
    _in_fork(_drawer_case, tmp_path, runs, how)


def _drawer_case(tmp_path, runs, how):
    import signal

    from cosim.plot_drawing import draw_all, reap

    sc, run = runs["paper-fig7"]
    jobs, fresh = _drawn_from_scratch(run, tmp_path, keep=False)
    frames = _made_with_a_drawer(sc, tmp_path)
    try:
        drawer = frames.drawer
        assert drawer is not None and drawer.state == "laid out"
        assert frames.made == [("tracking.png", "laid out"), ("estimates.png", "laid out")]
        if how == "drawer gone":
            os.kill(drawer.pid, signal.SIGKILL)
            os.waitpid(drawer.pid, 0)
        times: dict = {}
        portable = [FigureJob(j.func, (Columns.of(j.args[0]),) + j.args[1:], j.path, j.kwargs) for j in jobs]
        assert draw_all(portable, how == "side by side", frames, times) == [(j.name, None) for j in jobs]
    finally:
        frames.drop_drawer(kill=True)
        reap()
    for job, before in zip(jobs, fresh):
        assert Path(job.path).read_bytes() == before, job.name
    assert {"written: tracking.png", "written: estimates.png"} <= set(times)
    with pytest.raises(ChildProcessError):
        os.waitpid(drawer.pid, os.WNOHANG)  # the drawer ended and was waited for
