"""The compiled Model Exchange integrator (fmu/me.py, fmu/c/me_driver.c).

* the built-in FMI 3 ME plant against the CasADi reference (tests/fmu_fixtures.py), RODAS4 and the
  ROS34PW2 W-method with Jacobian reuse;
* events on the bouncing balls of tests/c_fmus.py (FMI 2 and 3): bounce time against the analytic
  sqrt(2 h0 / g), trajectories against the exact CS FMU, the floor, the time event (kick), inputs;
* the step compiled for the state dimension against the generic one (bit for bit);
* driver state get/set, errors.

Event-location tolerance: a state event is located to event_tol * max(1, |t|) s (default 1e-12)
and handled just past the crossing.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model
from fmpy.fmi3 import FMU3Model

from fmu.errors import FmuCallError, FmuUsageError
from fmu.me import TERMINATE, MeIntegrator, is_autonomous, needs_completed_integrator_step
from fmu_fixtures import H, TOL, model, reference, relative_errors, trim

FAST = {"method": "ros34pw2", "jacobian_reuse": 20}


class _Me:
    """An fmpy ME instance initialised at t = 0 (start values before init) with a MeIntegrator."""

    def __init__(self, path, start=None, **kw):
        md = read_model_description(str(path))
        self.md = md
        self.major = 2 if md.fmiVersion == "2.0" else 3
        self.dir = extract(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        cls = FMU2Model if self.major == 2 else FMU3Model
        tok = md.guid if self.major == 2 else md.instantiationToken
        self.fmu = cls(guid=tok, unzipDirectory=self.dir, modelIdentifier=md.modelExchange.modelIdentifier,
                       instanceName="me")
        self.fmu.instantiate()
        if self.major == 2:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=0.0)
        if start:
            self.set(start)
        self.fmu.exitInitializationMode()
        nx = md.numberOfContinuousStates if self.major == 2 else len(md.derivatives)
        kw.setdefault("autonomous", is_autonomous(path))
        self.me = MeIntegrator(self.fmu, self.major, nx, md.numberOfEventIndicators or 0, **kw)
        self.me.start(0.0)

    def set(self, values: dict):
        f = self.fmu.setReal if self.major == 2 else self.fmu.setFloat64
        f([self.vr[n] for n in values], list(values.values()))

    def get(self, names):
        f = self.fmu.getReal if self.major == 2 else self.fmu.getFloat64
        return np.array(f([self.vr[n] for n in names]))

    def run(self, t0, u, inputs, outputs):
        return self.me.run(t0, H, u, [self.vr[n] for n in inputs], [self.vr[n] for n in outputs])

    def close(self):
        self.me.close()
        self.fmu.terminate()
        self.fmu.freeInstance()
        self.fmu.freeLibrary()


def _plant(path, beta, **kw):
    tr = trim(beta)
    return _Me(path, {f"{s}_start": tr.x_si[s] for s in model().state_names}, **kw)


# ------------------------------------------------------------------------------------ built-in plant

def test_me3_declares_autonomous_and_nominals(fmu_me3):
    assert is_autonomous(fmu_me3)
    m = _plant(fmu_me3, 600)
    try:
        np.testing.assert_array_equal(m.me.nominals, [1.0, 1.0, 1e5, 1e5, 300.0, 300.0])
    finally:
        m.close()


@pytest.mark.parametrize("opts", [{}, FAST, {"autonomous": False}, {"method": "ros4l"}],
                         ids=["rodas4", "ros34pw2-reuse", "rodas4-ft", "ros4l"])
@pytest.mark.parametrize("case", [(600, "step", 0.25), (1100, "sine", 0.25)], ids=lambda c: f"{c[0]}-{c[1]}")
def test_me3_matches_reference(fmu_me3, case, opts):
    t, u, Yref = reference(*case)
    names = model().output_names
    m = _plant(fmu_me3, case[0], **opts)
    try:
        Y = m.run(0.0, u, ["u_valve"], names)
        st = m.me.stats
    finally:
        m.close()
    err = relative_errors(Y, Yref, names)
    worst = max(err, key=err.get)
    assert err[worst] <= TOL, f"{worst}: {err[worst]:.2e} ({err})"
    assert st["steps"] < 1.6 * len(u)   # about one internal step per fine step
    assert st["state_events"] == st["time_events"] == 0


def test_completed_step_called_as_declared(fmu_me3, ball2):  # noqa: F811
    """fmiCompletedIntegratorStep is left out for an FMU that declares it needs none (FMI 3.0:
    needsCompletedIntegratorStep, default false; FMI 2.0: completedIntegratorStepNotNeeded, default
    false), which has no step events: the same trajectory bit for bit as with the call."""
    def xml(version, attrs):
        return f'<fmiModelDescription fmiVersion="{version}"><ModelExchange modelIdentifier="m" {attrs}/>' \
               '</fmiModelDescription>'
    assert needs_completed_integrator_step(xml("2.0", ""))
    assert not needs_completed_integrator_step(xml("2.0", 'completedIntegratorStepNotNeeded="true"'))
    assert not needs_completed_integrator_step(xml("3.0", ""))
    assert needs_completed_integrator_step(xml("3.0", 'needsCompletedIntegratorStep="true"'))
    assert not needs_completed_integrator_step(fmu_me3) and not needs_completed_integrator_step(ball2)
    _same_runs(fmu_me3, 300, [dict(completed_step=None, **FAST), dict(completed_step=True, **FAST)],
               lambda m, kw: m.me.completed_step is (kw["completed_step"] is True))


def _same_runs(fmu, n: int, variants: list, check) -> None:
    """``n`` fine steps of the 1100-count sine from a plant built with each of ``variants`` (keyword
    arguments of _plant; ``check(plant, kw)`` says the variant took effect): the same outputs,
    states and statistics bit for bit."""
    _, u, _ = reference(1100, "sine", 0.25)
    u = u[:n]
    names = model().output_names
    runs = []
    for kw in variants:
        m = _plant(fmu, 1100, **kw)
        try:
            assert check(m, kw)
            runs.append((m.run(0.0, u, ["u_valve"], names), m.me.states, m.me.stats))
        finally:
            m.close()
    (Ya, xa, sa), (Yb, xb, sb) = runs
    np.testing.assert_array_equal(Ya, Yb)
    np.testing.assert_array_equal(xa, xb)
    assert sa == sb


def test_python_step_equals_compiled_run(fmu_me3):
    t, u, _ = reference(600, "step", 0.25)
    u = u[:200]
    names = ["dp", "beta"]
    a = _plant(fmu_me3, 600)
    b = _plant(fmu_me3, 600)
    try:
        Ya = a.run(0.0, u, ["u_valve"], names)
        Yb = np.empty_like(Ya)
        for k in range(len(u)):
            b.set({"u_valve": u[k]})
            assert b.me.step(k * H, H) == 0
            Yb[k] = b.get(names)
        np.testing.assert_array_equal(Ya, Yb)
        assert abs(b.me.time - len(u) * H) < 1e-15
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("opts", [{}, FAST, {"autonomous": False}, {"method": "ros4l"},
                                  {"method": "ra3pw", "jacobian_reuse": 5}],
                         ids=["rodas4", "ros34pw2-reuse", "rodas4-ft", "ros4l", "ra3pw-reuse"])
def test_fixed_size_step_repeats_generic(fmu_me3, opts):
    """The step compiled for nx = 6 (fmu/c/me_kernels.h) and the one for any nx: same bits."""
    _same_runs(fmu_me3, 400, [dict(fixed_kernels=True, **opts), dict(fixed_kernels=False, **opts)],
               lambda m, kw: m.me.fixed_kernel is kw["fixed_kernels"])


def test_driver_state_roundtrip(fmu_me3):
    _, u, _ = reference(1100, "sine", 0.25)
    names = ["dp", "omega"]
    m = _plant(fmu_me3, 1100, **FAST)
    try:
        m.run(0.0, u[:100], ["u_valve"], names)
        s_drv = m.me.get_state()
        s_fmu = m.fmu.getFMUState()
        Y1 = m.run(100 * H, u[100:300], ["u_valve"], names)
        m.fmu.setFMUState(s_fmu)
        m.me.set_state(s_drv)
        Y2 = m.run(100 * H, u[100:300], ["u_valve"], names)
        m.fmu.freeFMUState(s_fmu)
        # the reused Jacobian is not part of the state: equal to the integrator's tolerance
        np.testing.assert_allclose(Y2, Y1, rtol=1e-7, atol=1e-9)
        with pytest.raises(FmuUsageError):
            m.me.set_state(s_drv[:-8])
    finally:
        m.close()


def test_compiled_entry_points(fmu_me3):
    import ctypes

    m = _plant(fmu_me3, 600)
    try:
        fn = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)(
            m.me.step_address)
        assert fn(m.me.context_address, 0.0, H, 0) == 0
        assert m.me.stats["calls"] == 1
        assert abs(m.me.time - H) < 1e-18
    finally:
        m.close()


def test_errors_are_reported(fmu_me3):
    m = _plant(fmu_me3, 600, max_steps=1)
    try:
        m.set({"u_valve": 2.0})
        with pytest.raises(FmuCallError, match="more than 1 internal steps|step size"):
            m.me.step(0.0, 0.1)
    finally:
        m.close()
    with pytest.raises(FmuUsageError, match="method"):
        _plant(fmu_me3, 600, method="euler")


def test_missing_fmu_function_is_named(fmu_me3):
    """The integrator takes the FMU's functions from the library FMPy loaded (fmu.dll); one it
    needs and the library lacks is named in the error."""
    m = _plant(fmu_me3, 600)

    class Lib:   # the FMU's library without GetNominalsOfContinuousStates
        def __getattr__(self, name):
            if name == "fmi3GetNominalsOfContinuousStates":
                raise AttributeError(name)
            return getattr(m.fmu.dll, name)

    class Fmu:
        dll = Lib()
        component = m.fmu.component

    try:
        with pytest.raises(FmuUsageError, match="does not export fmi3GetNominalsOfContinuousStates"):
            MeIntegrator(Fmu(), 3, 6, m.me.nz)
    finally:
        m.close()


# ------------------------------------------------------------------------------------ events (balls)

G, E, H0, T_KICK, DV_KICK = 9.81, 0.7, 1.0, 1.5, 3.0
T_BOUNCE = math.sqrt(2 * H0 / G)   # 0.45152 s
OUTS = ["h", "v", "bounces"]


def _cs_run(path, u, t_end):
    from fmu.loader import FmuPlant

    with FmuPlant.open(path, kind="cs") as p:
        p.setup()
        io = p.bind(inputs=["a_in"], outputs=OUTS)
        return np.array([io.step(H, [x]).copy() for x in u[: int(round(t_end / H))]])


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def ball(request, ball2, ball3):  # noqa: F811
    return ball2 if request.param == 2 else ball3


@pytest.mark.parametrize("opts", [{}, FAST], ids=["rodas4", "ros34pw2-reuse"])
def test_bounce_time_located(ball, opts):
    m = _Me(ball, **opts)
    try:
        assert m.me.step(0.0, 0.6) == 0          # one call across the impact
        assert abs(m.me.last_event_time - T_BOUNCE) <= 1e-12 * 1.0 + 1e-14
        st = m.me.stats
        assert st["state_events"] >= 1 and st["root_iterations"] > 0
        vp = E * G * T_BOUNCE
        s = 0.6 - T_BOUNCE
        h, v, b = m.get(OUTS)
        assert b == 1
        assert abs(h - (vp * s - 0.5 * G * s * s)) < 1e-10
        assert abs(v - (vp - G * s)) < 1e-10
    finally:
        m.close()


@pytest.mark.parametrize("opts", [{}, FAST], ids=["rodas4", "ros34pw2-reuse"])
def test_ball_matches_exact_cs_with_kick_and_input(ball, opts):
    t_end = 2.5
    n = int(round(t_end / H))
    u = np.zeros(n)
    u[int(round(1.0 / H)):int(round(1.2 / H))] = 4.0     # input changes between fine steps
    Ycs = _cs_run(ball, u, t_end)
    m = _Me(ball, **opts)
    try:
        Y = m.run(0.0, u, ["a_in"], OUTS)
        st = m.me.stats
    finally:
        m.close()
    assert st["time_events"] == 1                          # the kick at t_kick
    np.testing.assert_array_equal(Y[:, 2], Ycs[:, 2])     # same bounces at the same fine steps
    assert np.max(np.abs(Y[:, :2] - Ycs[:, :2])) < 1e-8
    assert Y[:, 0].min() >= -1e-12                         # never through the floor
    k = int(round(T_KICK / H)) - 1                         # Y[k]: at t = 1.5 s, after the kick
    assert abs((Y[k, 1] - Y[k - 1, 1]) - (DV_KICK - G * H)) < 1e-9


def test_ball_single_large_steps(ball):
    """Large communication steps: events inside a call, internal steps clipped at the kick."""
    m = _Me(ball)
    try:
        for k in range(25):
            assert m.me.step(0.1 * k, 0.1) == 0
        assert m.me.stats["time_events"] == 1
        h_me, v_me, b_me = m.get(OUTS)
    finally:
        m.close()
    Ycs = _cs_run(ball, np.zeros(int(round(2.5 / H))), 2.5)
    assert b_me == Ycs[-1, 2]
    assert abs(h_me - Ycs[-1, 0]) < 1e-8 and abs(v_me - Ycs[-1, 1]) < 1e-8


def test_fixed_size_step_repeats_generic_through_events(ball):
    """nx = 2 with state events (the root finder re-takes steps), a time event and an input."""
    n = int(round(2.5 / H))
    u = np.zeros(n)
    u[int(round(1.0 / H)):int(round(1.2 / H))] = 4.0
    runs = []
    for fixed in (True, False):
        m = _Me(ball, fixed_kernels=fixed, **FAST)
        try:
            assert m.me.fixed_kernel is fixed
            runs.append((m.run(0.0, u, ["a_in"], OUTS), m.me.stats))
        finally:
            m.close()
    (Ya, sa), (Yb, sb) = runs
    assert sa["state_events"] >= 2 and sa["root_iterations"] > 0
    np.testing.assert_array_equal(Ya, Yb)
    assert sa == sb


def test_terminate_code_value():
    assert TERMINATE == 2   # like fmi2Discard: "code > 1" is a stop for compiled callers
