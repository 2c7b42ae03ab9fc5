"""The compiled controller instants (cosim/period_loop.py, cosim/c/period_loop.c) against the
master's Python loop, their oracle: every recorded column bit for bit (NaN where NaN), the same
summary, the same fault with the same message, time and rows."""
from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from cosim import fine_loop, period_loop
from cosim.api import load_scenario
from cosim.master import Master
from cosim.summary import compute_summary


def _load(name, overrides=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_scenario(name, overrides)


@pytest.fixture
def chunks(monkeypatch):
    """The number of calls of the compiled loop."""
    calls = []
    run = period_loop.PeriodLoop.run
    monkeypatch.setattr(period_loop.PeriodLoop, "run", lambda self, *a: calls.append(a) or run(self, *a))
    return calls


def _run(sc, compiled: bool):
    m = Master(sc)
    m.period_loop = compiled
    return m.setup().run()


def _summary(res) -> str:
    s = compute_summary(res)
    for k in ("wall_time_s", "real_time_factor"):
        s.pop(k)
    return json.dumps(s, sort_keys=True, default=str)


def _same(a, b):
    ra, rb = a.recorder, b.recorder
    assert ra.names == rb.names
    assert ra.n == rb.n
    for i, name in enumerate(ra.names):
        assert np.array_equal(ra.data[:ra.n, i], rb.data[:rb.n, i], equal_nan=True), name
    assert (a.status, a.message, a.fault_time, a.sim_time) == (b.status, b.message, b.fault_time, b.sim_time)
    assert _summary(a) == _summary(b)


def _compare(sc, chunks):
    a = _run(sc, True)
    assert chunks, "the run did not take the compiled loop"
    n = len(chunks)
    b = _run(sc, False)
    assert len(chunks) == n, "the Python loop called the compiled one"
    _same(a, b)
    return a


CASES = {
    "paper-fig7": ("paper-fig7", None),
    "paper-fig6": ("paper-fig6", {"duration": 8.0}),
    "paper-order3": ("paper-order3", {"duration": 8.0}),
    "payload-change": ("payload-change", None),     # a timed event (plant parameters) at 20 s
    "supply-drop": ("supply-drop", None),
    "noise": ("paper-fig7", {"duration": 7.0, "noise_counts": 0.5}),
    "delay-decimation-round": ("paper-fig7", {"duration": 7.0, "sensor.delay": 2, "outputs.decimation": 3,
                                              "sensor.encoder_mode": "round"}),
    "fmi3-cs": ("paper-fig7", {"duration": 7.0, "plant.fmi_version": 3, "plant.fmu_kind": "cs"}),
    "fmi3-me": ("paper-fig7", {"duration": 7.0, "plant.fmi_version": 3, "plant.fmu_kind": "me"}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_samples_equal_the_python_loop(case, chunks):
    res = _compare(_load(*CASES[case]), chunks)
    assert res.status == "ok"


# the fault of each comes mid-run (about 0.8 s and 5.8 s), after the switch for the last two
FAULTS = {
    "stroke": ({"plant.stroke_counts": [540, 660]}, "left the stroke"),
    "p_max": ({"limits.p_max": 5.1e5}, "p_a = 5.111e+05 Pa is outside the physical limits"),
    "p_min": ({"limits.p_min": 4.65e5}, "p_b = 4.638e+05 Pa is outside the physical limits"),
    "output_limit": ({"plant.output_limit": 5.1e5}, "exceeds plant.output_limit"),
}


@pytest.mark.parametrize("case", list(FAULTS))
def test_a_fault_mid_run_is_the_same(case, chunks):
    overrides, fragment = FAULTS[case]
    res = _compare(_load("paper-fig7", {"duration": 8.0, **overrides}), chunks)
    assert res.status == "fault" and fragment in res.message
    assert 0.5 < res.fault_time < 7.9


@pytest.mark.parametrize("overrides", [{}, {"sensor.delay": 2, "outputs.decimation": 2}])
def test_events_on_the_controller_are_the_same(chunks, overrides):
    """Timed events at the first sample and mid-run (the delay's line and the decimation carry
    over between the compiled and the Python samples)."""
    sc = _load("paper-fig7", {"duration": 9.0, **overrides})
    from cosim.scenario import Event

    sc.events = [Event(time=0.0, set={"controller.forgetting": 0.985}),
                 Event(time=3.0, set={"controller.estimation": False}),
                 Event(time=6.0, set={"controller.poles.wn": 15.0, "controller.forgetting": 0.99}),
                 Event(time=7.0, set={"reference.nominal": 620.0, "controller.estimation": True})]
    res = _compare(sc, chunks)
    due = [round(ev["applied_at_s"] / sc.Ts) for ev in res.events]
    assert len(due) == 4
    # the compiled loop stops before each event's sample: the master runs it in Python
    assert not [(j, j_end, k) for j, j_end in chunks for k in due if j <= k < j_end]


def _fail_at(n_calls: int):
    """A fine loop that fails in its ``n_calls``-th period as an FMU's doStep error does."""
    ffi, lib = fine_loop.load_library()
    count = [0]

    def run(c, n, cmd, extra):
        count[0] += 1
        if count[0] == n_calls:
            c.where, c.k_done = lib.PN_FINE_AT_STEP, 17
            return 3
        return lib.pn_fine_loop_run(c, n, cmd, extra)

    return ffi.callback("int(pn_fine_loop *, int, double, double *)", run)


def test_a_plant_step_error_is_the_same(monkeypatch, chunks):
    """The failing period is the 300th, inside a compiled chunk: the same fault, message and rows."""
    init = fine_loop.NativeBlock.__init__
    failing = []

    def patched(self, *a, **k):
        init(self, *a, **k)
        failing.append(_fail_at(300))   # kept alive while the run uses it
        self._run = failing[-1]

    monkeypatch.setattr(fine_loop.NativeBlock, "__init__", patched)
    res = _compare(_load("paper-fig7", {"duration": 6.0}), chunks)
    assert res.status == "fault" and res.message.startswith("plant step failed: FMU doStep failed")
    assert res.fault_time == pytest.approx(299 / 91)


def test_a_non_finite_controller_output_is_the_same(monkeypatch, chunks):
    """The compiled controller never returns NaN; a wrapped one that does at sample 400 ends both
    loops with the same fault (the compiled loop calls the controller through its pointer)."""
    from controller import AdaptivePolePlacement, kernels

    ffi, lib = kernels.load()
    step = AdaptivePolePlacement.step
    count = [0]

    def c_step(ctx, y, e, estimate, adapting):
        count[0] += 1
        u = lib.pn_adaptive_step(ffi.cast("pn_adaptive *", ctx), y, e, estimate, adapting)
        return math.nan if count[0] == 400 else u

    cb = ffi.callback("double(void *, double, double, int, int)", c_step)
    init = period_loop.PeriodLoop.__init__

    def patched_init(self, *a, **k):
        init(self, *a, **k)
        self._c.ctrl_fn = self._ffi.cast("void *", int(ffi.cast("uintptr_t", cb)))

    def py_step(self, t, y, y_ref):
        u = step(self, t, y, y_ref)
        count[0] += 1
        return math.nan if count[0] == 400 else u

    monkeypatch.setattr(period_loop.PeriodLoop, "__init__", patched_init)
    a = _run(_load("paper-fig7", {"duration": 6.0}), True)
    assert chunks
    count[0] = 0
    monkeypatch.setattr(AdaptivePolePlacement, "step", py_step)
    b = _run(_load("paper-fig7", {"duration": 6.0}), False)
    _same(a, b)
    assert a.status == "fault" and a.message == "the controller output is not finite (u = nan)"
    assert a.fault_time == pytest.approx(399 / 91)


@pytest.mark.parametrize("what", ["lead", "estimator", "profile", "master"])
def test_what_the_compiled_loop_does_not_cover_runs_in_python(what, chunks):
    overrides = {"duration": 2.0}
    if what == "lead":
        overrides["controller.kind"] = "lead"
    if what == "estimator":
        overrides["controller.estimator"] = "bcls"
    m = Master(_load("paper-fig7", overrides))
    if what == "master":
        m.period_loop = False
    res = m.setup().run(profile=what == "profile")
    assert res.status == "ok" and not chunks


def _arm3(fmu, kind):
    """A third-party plant driven by the D/A voltage (no analog loop, no pressures: NaN columns)."""
    from cosim.scenario import scenario_from_dict

    cpr, J, tau = 4_000_000, 0.15, 0.015
    return scenario_from_dict({
        "name": "arm3", "duration": 7.0, "seed": 1,
        "plant": {"kind": "fmu", "fmu": str(fmu), "fmu_kind": kind,
                  "mapping": {"input": "u", "input_kind": "command", "beta": "beta", "dp": None,
                              "p_a": None, "p_b": None}},
        "reference": {"nominal": 0.0, "components": [{"kind": "sine", "amplitude": 20000.0, "frequency": 0.5},
                                                     {"kind": "sine", "amplitude": 3000.0, "frequency": 2.0},
                                                     {"kind": "sine", "amplitude": 1000.0, "frequency": 7.0}]},
        "controller": {"kind": "adaptive", "order": 3, "forgetting": 0.995, "switch_time": 4.0,
                       "lead": {"J_hat": J * (2 * math.pi / cpr), "tau": tau, "crossover_hz": 2.0},
                       "poles": {"wn": 12.0, "zeta": 0.8}},
        "sensor": {"counts_per_rev": cpr, "dac_bits": 24},
        "rates": {"fine_ratio": 3},
        "outputs": {"plots": False}})


@pytest.mark.parametrize("fixture, kind", [("arm3_2", "cs"), ("arm3_3", "me")])
def test_a_command_input_plant_is_the_same(fixture, kind, request, chunks):
    res = _compare(_arm3(request.getfixturevalue(fixture), kind), chunks)
    assert res.status == "ok" and np.isnan(res.recorder.column("p_a_Pa")).all()
