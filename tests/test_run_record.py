"""The frozen-time radii of results.csv (id_design_radius, id_unstable_design, id_lead_radius):
computed in batches after the rows are recorded, they equal np.roots applied row by row."""
import math

import numpy as np
import pytest

from controller.health import closed_loop_radii, closed_loop_radii_few, closed_loop_radius
from cosim.master import Master
from cosim.run_record import RunRecorder
from cosim.scenario import scenario_from_dict
from cosim_fakes import FakePlant


def _reference_radius(theta, l, p) -> float:
    """The radius the recorder computed per row before the batches: np.roots of A L + B P."""
    th = np.asarray(theta, dtype=float)
    n = th.size // 2
    al = np.convolve(np.r_[1.0, th[:n]], np.asarray(l, dtype=float))
    bp = np.convolve(np.r_[0.0, th[n:]], np.asarray(p, dtype=float))
    c = np.zeros(max(al.size, bp.size))
    c[:al.size] += al
    c[:bp.size] += bp
    if not np.all(np.isfinite(c)) or c[0] == 0.0:
        return math.nan
    r = np.roots(np.trim_zeros(c, "b"))
    return float(np.max(np.abs(r))) if r.size else 0.0


def _same(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a[~np.isnan(a)], b[~np.isnan(b)], rtol=1e-12, atol=0.0)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
@pytest.mark.parametrize("nl, np_", [(1, 1), (2, 2), (2, 3), (3, 3), (4, 2)])
def test_batched_radii_equal_np_roots_row_by_row(n, nl, np_):
    rng = np.random.default_rng(100 * n + 10 * nl + np_)
    N = 200
    th = rng.standard_normal((N, 2 * n)) * 10.0 ** rng.integers(-3, 2, (N, 2 * n))
    L = rng.standard_normal((N, nl))
    P = 0.05 * rng.standard_normal((N, np_))
    # exact zeros (trailing ones drop the degree, a leading one gives nan) and non-finite estimates
    L[rng.random((N, nl)) < 0.05] = 0.0
    P[rng.random((N, np_)) < 0.1] = 0.0
    th[rng.random((N, 2 * n)) < 0.02] = np.nan
    th[rng.random((N, 2 * n)) < 0.01] = np.inf
    got = closed_loop_radii(th, L, P)
    want = [_reference_radius(th[i], L[i], P[i]) for i in range(N)]
    _same(got, want)
    assert np.isnan(got).any() and np.isfinite(got).any()   # both kinds of rows were exercised
    # the per-row path of a durable recorder gives the same numbers
    _same(closed_loop_radii_few([(th[i].tolist(), L[i].tolist(), P[i].tolist()) for i in range(N)]), want)
    assert closed_loop_radius(th[3], L[3], P[3]) == got[3] or math.isnan(got[3])


def test_shared_compensator_and_degenerate_polynomials():
    th = np.array([[-1.8, 0.81, 0.02, 0.018], [-1.5, 0.6, 0.0, 0.0]])
    _same(closed_loop_radii(th, [1.0, -0.6], [0.05, -0.048]),
          [_reference_radius(t, [1.0, -0.6], [0.05, -0.048]) for t in th])
    # B = 0, L = 1: A alone; a constant polynomial has no roots
    assert closed_loop_radii([[0.0, 0.0]], [1.0], [1.0])[0] == 0.0
    with pytest.raises(ValueError, match="at least one coefficient"):
        closed_loop_radii(th, [], [1.0])
    with pytest.raises(ValueError, match=r"shape \(m,\) or \(2, m\)"):
        closed_loop_radii(th, np.ones((3, 2)), [1.0])


LEAD = {"K": 0.05, "z0": 0.96, "p0": 0.6}


def _adaptive_scenario(duration, **controller):
    return scenario_from_dict({
        "name": "fake-adaptive", "duration": duration,
        "plant": {"kind": "fmu", "fmu": "unused.fmu", "mapping": {"input_kind": "command"}},
        "reference": {"nominal": 600, "components": [{"kind": "sine", "amplitude": 20, "frequency": 1.0}]},
        "controller": {"kind": "adaptive", "order": 2, "switch_time": 0.6, "lead": LEAD, **controller},
        "analog": {"kp": 1.5e-5, "dp_gain": 4e4}})


def _check_radii(res, sc):
    rec = res.recorder
    n = sc.controller.order
    th = np.column_stack([rec.column(f"theta_a{i+1}") for i in range(n)] +
                         [rec.column(f"theta_b{i+1}") for i in range(n)])
    L = np.column_stack([rec.column(f"l{i}") for i in range(max(n, 2))])
    P = np.column_stack([rec.column(f"p{i}") for i in range(max(n, 2))])
    # NaN in the recorded L, P is the padding of a shorter compensator
    want = [_reference_radius(th[k], L[k][~np.isnan(L[k])], P[k][~np.isnan(P[k])]) for k in range(rec.n)]
    got = rec.column("id_design_radius")
    _same(got, want)
    assert np.isfinite(got).all()
    adapting = rec.column("adapting") > 0.5
    assert adapting.any() and (~adapting).any()
    np.testing.assert_array_equal(rec.column("id_unstable_design"), np.where(adapting, got >= 1.0, 0.0))
    lead_r = rec.column("id_lead_radius")
    ll, pl = [1.0, -LEAD["p0"]], [LEAD["K"], -LEAD["K"] * LEAD["z0"]]
    _same(lead_r, [_reference_radius(th[k], ll, pl) for k in range(rec.n)])
    # before the switch the compensator in use is the lead: both radii are the same numbers
    np.testing.assert_array_equal(lead_r[~adapting], got[~adapting])
    assert np.isfinite(lead_r).all()


@pytest.mark.parametrize("batch", [1, 7, 10_000])
def test_the_run_fills_every_rows_radii_whatever_the_batch(monkeypatch, batch):
    monkeypatch.setattr(RunRecorder, "BATCH", batch)
    sc = _adaptive_scenario(1.5)
    res = Master(sc, plant=FakePlant()).setup().run()
    assert res.status == "ok"
    _check_radii(res, sc)


def test_a_fault_keeps_the_radii_of_the_rows_recorded_since_the_last_batch(monkeypatch):
    monkeypatch.setattr(RunRecorder, "BATCH", 16)
    sc = _adaptive_scenario(2.0)
    res = Master(sc, plant=FakePlant(fail_at=1.03)).setup().run()
    assert res.status == "fault" and res.recorder.n % 16 != 0
    _check_radii(res, sc)


def _crashy_adaptive(fmu, mode, crash_time=0.7):
    return scenario_from_dict({
        "name": "crashy-adaptive", "duration": 1.2,
        "plant": {"kind": "fmu", "fmu": str(fmu), "parameters": {"crash_mode": mode, "crash_time": crash_time},
                  "mapping": {"input": "u", "input_kind": "command", "beta": "beta", "dp": "", "p_a": "", "p_b": ""}},
        "reference": {"nominal": 0.0, "components": [{"kind": "sine", "amplitude": 20, "frequency": 2.0}]},
        "controller": {"kind": "adaptive", "order": 2, "switch_time": 0.4, "lead": LEAD},
        "rates": {"fine_ratio": 2}, "outputs": {"plots": False}})


def test_the_isolations_child_records_complete_rows_even_when_the_fmu_kills_it(crashy2, tmp_path):
    """The child's recorder outlives it (durable): its rows carry their radii before a crash."""
    from cosim.runner import run_to_dir

    sc = _crashy_adaptive(crashy2, 1)
    s = run_to_dir(sc, tmp_path / "crash", isolate="always")
    assert s["status"] == "fault" and "SIGSEGV" in s["message"]
    import pandas as pd

    df = pd.read_csv(tmp_path / "crash" / "results.csv")
    assert len(df) > 40 and df["adapting"].iloc[-1] == 1.0
    assert np.isfinite(df["id_design_radius"]).all() and np.isfinite(df["id_lead_radius"]).all()
    healthy = _crashy_adaptive(crashy2, 0)
    run_to_dir(healthy, tmp_path / "child", isolate="always")
    run_to_dir(healthy, tmp_path / "here", isolate="never")
    assert (tmp_path / "child" / "results.csv").read_bytes() == (tmp_path / "here" / "results.csv").read_bytes()


@pytest.mark.parametrize("estimator", ["rls", "robust"])
@pytest.mark.parametrize("fail_at", [None, 1.03])
def test_the_adaptive_controllers_one_call_rows_equal_the_generic_rows(monkeypatch, estimator, fail_at):
    """The rows of AdaptivePolePlacement.recorded() (P_trace summed per batch, rows added per
    batch) are the generic path's numbers bit for bit, also when a fault ends the run mid-batch."""
    from controller.adaptive import AdaptivePolePlacement

    monkeypatch.setattr(RunRecorder, "BATCH", 16)
    sc = _adaptive_scenario(1.5, estimator=estimator, **({"order": 3} if estimator == "robust" else {}))
    fast = Master(sc, plant=FakePlant(fail_at=fail_at)).setup().run()
    monkeypatch.delattr(AdaptivePolePlacement, "recorded")
    generic = Master(sc, plant=FakePlant(fail_at=fail_at)).setup().run()
    assert fast.status == generic.status == ("ok" if fail_at is None else "fault")
    a, b = fast.recorder, generic.recorder
    assert a.n == b.n and a.n % 16 != 0
    assert np.isfinite(a.column("P_trace")).all()
    assert np.array_equal(a.data[:a.n], b.data[:b.n], equal_nan=True)


def test_recorder_add_rows_grows_and_appends_in_order():
    from cosim.recorder import Recorder

    rec = Recorder([("a", "1", ""), ("b", "1", "")], 2)
    rec.add([0.0, 1.0])
    rec.add_rows([[2.0, 3.0], [4.0, 5.0], [6.0, 7.0]])
    rec.add_rows([])
    assert rec.n == 4 and len(rec.data) >= 4
    np.testing.assert_array_equal(rec.column("b"), [1.0, 3.0, 5.0, 7.0])


RADII = ["id_design_radius", "id_unstable_design", "id_lead_radius"]


@pytest.mark.parametrize("fail_at", [None, 1.03])
def test_radii_later_leaves_only_the_radii_to_complete_and_then_equals_a_run_that_filled_them(monkeypatch, fail_at):
    """Master.run(radii_later=True), what pneumo run uses to hand its figures over sooner: the rows
    and P_trace are there at once, the last batch's radii nan until complete(); then the same
    numbers bit for bit as a run that filled them (also after a fault)."""
    monkeypatch.setattr(RunRecorder, "BATCH", 16)
    sc = _adaptive_scenario(1.5)
    now = Master(sc, plant=FakePlant(fail_at=fail_at)).setup().run()
    later = Master(sc, plant=FakePlant(fail_at=fail_at)).setup().run(radii_later=True)
    a, b = now.recorder, later.recorder
    assert a.n == b.n and a.n % 16 != 0 and not a.pending and b.pending
    radii = [b.names.index(c) for c in RADII]
    others = [i for i in range(len(b.names)) if i not in radii]
    assert np.array_equal(a.data[:a.n, others], b.data[:b.n, others], equal_nan=True)
    tail = b.data[(b.n // 16) * 16:b.n, radii]
    assert tail.size and np.isnan(tail).all()          # the last batch's radii: not yet
    assert np.isfinite(b.data[:(b.n // 16) * 16, radii[0]]).all()   # the full batches': filled as they ended
    b.complete()
    assert not b.pending
    assert np.array_equal(a.data[:a.n], b.data[:b.n], equal_nan=True)
    b.complete()   # once: a second call does nothing
    assert np.array_equal(a.data[:a.n], b.data[:b.n], equal_nan=True)


def test_a_recorder_with_deferred_columns_completes_them_before_it_writes_them(tmp_path):
    from cosim.recorder import Recorder

    rec = Recorder([("a", "1", ""), ("twice_a", "1", "")], 4)
    rec.add_rows([[1.0, math.nan], [2.0, math.nan]])

    def fill():
        rec.data[:rec.n, 1] = 2.0 * rec.data[:rec.n, 0]

    rec.defer(fill)
    with pytest.raises(RuntimeError, match="complete"):
        rec.defer(fill)
    assert np.isnan(rec.column("twice_a")).all()    # column() reads what is there
    rec.write_csv(tmp_path / "r.csv")
    assert (tmp_path / "r.csv").read_text() == "a,twice_a\n1,2\n2,4\n"
    assert not rec.pending
    rec.defer(fill)
    assert rec.to_dataframe()["twice_a"].tolist() == [2.0, 4.0]


def test_pneumo_runs_figures_are_handed_over_before_the_radii_and_its_results_have_them(monkeypatch, tmp_path):
    """run_to_dir (pneumo run's path) submits the figures while the radii are still to be
    computed, and writes results.csv with every row's radii."""
    import pandas as pd

    from cosim.figure_jobs import IN_PROCESS
    from cosim.runner import run_to_dir

    def run_master(sc, fmu_log=None, progress=False, profile=False, isolate="auto", timeout=None,
                   plant_cache=None, radii_later=False):
        return Master(sc, plant=FakePlant()).setup().run(radii_later=radii_later)

    seen = []

    class Plotter:
        def prepare(self, frames):
            return None

        def submit(self, jobs):
            seen.extend(job.args[0].pending for job in jobs)
            return IN_PROCESS.submit([])

        def abort(self):
            pass

    monkeypatch.setattr(RunRecorder, "BATCH", 16)
    monkeypatch.setattr("cosim.runner.run_master", run_master)
    sc = _adaptive_scenario(1.5)
    s = run_to_dir(sc, tmp_path / "out", plots=True, plotter=Plotter())
    assert s["status"] == "ok" and seen and all(seen)
    df = pd.read_csv(tmp_path / "out" / "results.csv")
    assert len(df) % 16 != 0 and df[RADII].notna().all().all()


@pytest.mark.parametrize("profile", [False, True])
def test_a_completed_run_counts_the_radii_in_its_wall_time_as_a_run_that_filled_them(monkeypatch, profile):
    """RunResult.completed(): the deferred radii filled, their time added to wall_time (and to a
    profiled run's total_s and other_s): real_time_factor means what it meant."""
    sc = _adaptive_scenario(1.5)
    later = Master(sc, plant=FakePlant()).setup().run(profile=profile, radii_later=True)
    done = later.completed()
    assert done is not later and not done.recorder.pending and done.recorder is later.recorder
    dt = done.wall_time - later.wall_time
    assert dt > 0.0
    if profile:
        assert done.profile["total_s"] == pytest.approx(later.profile["total_s"] + dt)
        assert done.profile["other_s"] == pytest.approx(later.profile["other_s"] + dt)
        assert done.profile["plant_s"] == later.profile["plant_s"]
    else:
        assert done.profile == later.profile == {}
    assert done.completed() is done
    _check_radii(done, sc)
