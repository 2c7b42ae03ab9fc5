"""The C test FMUs of tests/c_fmus.py: validation, ball events (ME with FMPy's CVode against the exact
CS and closed-form bounce times), arm3 ME vs CS vs closed form, linear (arrays, structural parameter
n, Float32/Int32/Boolean), and the error statuses of wrong calls."""
from __future__ import annotations

import ctypes
import math
import shutil
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.simulation import instantiate_fmu
from fmpy.validation import validate_fmu

from c_fmus import build_test_fmu, simulate_linear_n

ALL = ["ball2", "ball3", "ball2_me", "ball3_me", "arm3_2", "arm3_3", "arm3_2_me", "arm3_3_me", "linear3",
       "linear3_me"]
G, E, H0, T_KICK, DV_KICK = 9.81, 0.7, 1.0, 1.5, 3.0
RTOL_ME = 1e-10


# ----------------------------------------------------------------------------------------- helpers

def ball_exact(t_grid, a_in=0.0, t_end=None):
    """Closed-form ball (h0 = 1, v0 = 0): returns (h, v, bounces) on t_grid and the impact times."""
    a = a_in - G
    t, h, v, n, kicked = 0.0, H0, 0.0, 0, False
    impacts, events = [], []          # events: (time, h, v, n) after each event
    t_end = t_grid[-1] if t_end is None else t_end
    while t < t_end:
        disc = v * v - 2 * a * h
        s = (-v - math.sqrt(disc)) / a if disc >= 0 else math.inf    # the downward root (a < 0)
        if not kicked and t + s > T_KICK:
            dt = T_KICK - t
            h, v, t, kicked = h + v * dt + a * dt * dt / 2, v + a * dt + DV_KICK, T_KICK, True
        else:
            v, h, t, n = -E * (v + a * s), 0.0, t + s, n + 1
            impacts.append(t)
            if abs(v) < 1e-3:          # comes to rest
                events.append((t, 0.0, 0.0, n, 0.0))
                break
        events.append((t, h, v, n, a))
    H, V, N = np.empty(len(t_grid)), np.empty(len(t_grid)), np.empty(len(t_grid))
    for i, ti in enumerate(t_grid):
        t0, h0, v0, n0, a0 = 0.0, H0, 0.0, 0, a
        for ev in events:
            if ev[0] <= ti:
                t0, h0, v0, n0, a0 = ev
        dt = ti - t0
        H[i], V[i], N[i] = h0 + v0 * dt + a0 * dt * dt / 2, v0 + a0 * dt, n0
    return H, V, N, impacts


def arm3_exact(t, u=1.0, tau=0.015, J_hat=0.15, gain=1.0):
    p = gain * u
    e = np.exp(-t / tau)
    beta = p / J_hat * (t ** 2 / 2 - tau * t + tau ** 2 * (1 - e))
    omega = p / J_hat * (t - tau * (1 - e))
    return beta, omega, p * (1 - e)


def oscillator_exact(t, x0=1.0):
    """x'' + 0.8 x' + 4 x = 0, x(0) = x0, x'(0) = 0 (the default n = 2 linear FMU)."""
    wd = math.sqrt(4 - 0.16)
    e = np.exp(-0.4 * t)
    x1 = x0 * e * (np.cos(wd * t) + 0.4 / wd * np.sin(wd * t))
    x2 = -x0 * 4 / wd * e * np.sin(wd * t)
    return x1, x2


def relerr(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300)


class Instance:
    """An instantiated FMU with its log messages collected in .messages (for the error tests)."""

    def __init__(self, path, fmi_type):
        self.md = read_model_description(path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = extract(path)
        self.messages = []

        def logger(*args):
            msg = args[-1]
            self.messages.append(msg.decode() if isinstance(msg, bytes) else str(msg))

        self.fmu = instantiate_fmu(self.dir, self.md, fmi_type, logger=logger)

    def close(self):
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)

    def expect_error(self, fn, *args, match=None):
        n = len(self.messages)
        with pytest.raises(FMICallException) as exc:
            fn(*args)
        assert exc.value.status == 3, exc.value          # fmi2Error == fmi3Error == 3
        if match is not None:
            assert any(match in m for m in self.messages[n:]), self.messages[n:]


@pytest.fixture
def instance():
    made = []

    def make(path, fmi_type="ModelExchange"):
        made.append(Instance(path, fmi_type))
        return made[-1]

    yield make
    for i in made:
        i.close()


# -------------------------------------------------------------------------------------- validation

@pytest.mark.parametrize("name", ALL)
def test_archives_validate(name, request):
    path = request.getfixturevalue(name)
    assert validate_fmu(str(path)) == []
    md = read_model_description(path, validate=True)
    assert md.modelExchange is not None
    assert (md.coSimulation is None) == name.endswith("_me")
    platform = "linux64" if md.fmiVersion == "2.0" else "x86_64-linux"
    ident = md.modelExchange.modelIdentifier
    with zipfile.ZipFile(path) as zf:
        assert f"binaries/{platform}/{ident}.so" in zf.namelist()
    assert md.modelExchange.canGetAndSetFMUstate


def test_cs_only_archive(tmp_path):
    md = read_model_description(build_test_fmu("arm3", 3, tmp_path, interfaces=("cs",)), validate=True)
    assert md.modelExchange is None and md.coSimulation is not None


def test_declared_structure(ball3, arm3_2, linear3):
    md = read_model_description(ball3)
    v = {x.name: x for x in md.modelVariables}
    assert (v["h"].valueReference, v["h"].causality, v["h"].unit) == (1, "output", "m")
    assert v["bounces"].variability == "discrete" and v["a_in"].causality == "input"
    assert md.numberOfContinuousStates == 2 and md.numberOfEventIndicators == 1
    md = read_model_description(arm3_2)
    v = {x.name: x for x in md.modelVariables}
    # no direct feedthrough: the outputs depend on states only
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert deps == {"beta": {"beta"}, "omega": {"omega"}, "P": {"P"}}
    assert {d.name for d in next(u for u in md.derivatives if u.variable.name == "der(P)").dependencies} \
        == {"u", "P"}
    assert v["tau"].variability == "tunable" and v["beta0"].variability == "fixed"
    md = read_model_description(linear3)
    v = {x.name: x for x in md.modelVariables}
    assert v["n"].causality == "structuralParameter" and v["n"].type == "UInt64"
    assert v["A"].shape == (2, 2) and v["x"].shape == (2,) and v["der(x)"].shape == (2,)
    assert (v["y32"].type, v["k32"].type, v["mode"].type, v["flag"].type) == ("Float32", "Float32", "Int32",
                                                                              "Boolean")
    assert md.numberOfContinuousStates == 2


# -------------------------------------------------------------------------------------------- ball

@pytest.mark.parametrize("name", ["ball2", "ball3"])
def test_ball_cs_is_exact(name, request):
    path = request.getfixturevalue(name)
    for dt in (0.001, 0.1):       # impacts and the kick inside large steps are handled exactly
        cs = simulate_fmu(path, fmi_type="CoSimulation", stop_time=2.5, output_interval=dt)
        H, V, N, _ = ball_exact(cs["time"])
        assert np.max(np.abs(cs["h"] - H)) < 1e-11
        assert np.max(np.abs(cs["v"] - V)) < 1e-10
        assert np.array_equal(cs["bounces"], N)


@pytest.mark.parametrize("name", ["ball2", "ball3"])
def test_ball_me_events(name, request):
    path = request.getfixturevalue(name)
    me = simulate_fmu(path, fmi_type="ModelExchange", relative_tolerance=RTOL_ME, stop_time=2.5,
                      output_interval=0.001, record_events=True)
    t, b = me["time"], me["bounces"]
    me_impacts = t[1:][np.diff(b) > 0]
    _, _, _, impacts = ball_exact(np.array([2.5]))
    assert impacts[0] == pytest.approx(math.sqrt(2 * H0 / G), abs=1e-12)
    assert math.sqrt(2 / 9.81) == pytest.approx(0.4515, abs=1e-4)
    assert len(me_impacts) == len(impacts) == 23            # the last ones in the Zeno tail before rest
    assert np.max(np.abs(me_impacts[:8] - impacts[:8])) < 1e-7
    assert np.max(np.abs(me_impacts - impacts)) < 1e-5       # errors grow in the tail of tiny bounces
    assert me_impacts[0] == pytest.approx(0.45152364, abs=1e-7)
    # the kick: v jumps by dv_kick at exactly t_kick
    k = np.flatnonzero(t == T_KICK)
    assert len(k) >= 2 and me["v"][k[-1]] - me["v"][k[0]] == pytest.approx(DV_KICK, abs=1e-9)
    assert me["h"].min() > -1e-6
    # and the whole trajectory agrees with the exact CS one
    me = simulate_fmu(path, fmi_type="ModelExchange", relative_tolerance=RTOL_ME, stop_time=2.5,
                      output_interval=0.001)
    cs = simulate_fmu(path, fmi_type="CoSimulation", stop_time=2.5, output_interval=0.001)
    # (FMPy also records the left and right limits at events close to output points: take the last row)
    idx = np.searchsorted(me["time"], cs["time"] + 1e-12, side="right") - 1
    assert np.allclose(me["time"][idx], cs["time"], rtol=0, atol=1e-9)
    assert np.max(np.abs(me["h"][idx] - cs["h"])) < 1e-6
    assert me["h"].min() > -1e-6


def test_ball_input_and_rest(ball3, ball2_me, ball3_me):
    # a_in = 2 m/s2: first impact at sqrt(2 h0 / (g - a_in)), CS and ME
    t1 = math.sqrt(2 * H0 / (G - 2.0))
    cs = simulate_fmu(ball3, fmi_type="CoSimulation", start_values={"a_in": 2.0}, stop_time=1.0,
                      output_interval=0.01)
    i = np.argmax(cs["bounces"] >= 1)
    assert cs["time"][i - 1] < t1 <= cs["time"][i]
    # rest (Zeno-safe): without the kick the ball comes to rest at h = 0 after finitely many impacts
    for fmi_type, path in (("CoSimulation", ball3), ("ModelExchange", ball2_me), ("ModelExchange", ball3_me)):
        r = simulate_fmu(path, fmi_type=fmi_type, relative_tolerance=RTOL_ME, stop_time=5.0,
                         start_values={"t_kick": 100.0}, output_interval=0.01)
        assert r["h"][-1] == 0.0 and r["v"][-1] == 0.0 and r["h"].min() > -1e-6
        assert 15 <= r["bounces"][-1] <= 30


# -------------------------------------------------------------------------------------------- arm3

@pytest.mark.parametrize("name", ["arm3_2", "arm3_3"])
def test_arm3_me_cs_exact(name, request):
    path = request.getfixturevalue(name)
    sv = {"u": 1.0}
    cs = simulate_fmu(path, fmi_type="CoSimulation", start_values=sv, output_interval=0.001)
    me = simulate_fmu(path, fmi_type="ModelExchange", start_values=sv, relative_tolerance=RTOL_ME,
                      output_interval=0.001)
    beta, omega, P = arm3_exact(cs["time"])
    assert relerr(cs["beta"], beta) < 1e-12 and relerr(cs["omega"], omega) < 1e-12 and relerr(cs["P"], P) < 1e-12
    assert relerr(me["beta"], cs["beta"]) < 1e-6
    assert relerr(me["omega"], cs["omega"]) < 1e-6
    assert relerr(me["P"], cs["P"]) < 1e-6


def test_arm3_parameters_and_me_only(arm3_3, arm3_2_me, arm3_3_me):
    sv = {"u": 2.0, "gain": 0.5, "tau": 0.03, "beta0": 0.1, "omega0": -0.2}
    cs = simulate_fmu(arm3_3, fmi_type="CoSimulation", start_values=sv, output_interval=0.002)
    beta, omega, _ = arm3_exact(cs["time"], u=2.0, tau=0.03, gain=0.5)
    assert relerr(cs["beta"], beta + 0.1 - 0.2 * cs["time"]) < 1e-12
    assert relerr(cs["omega"], omega - 0.2) < 1e-12
    for path in (arm3_2_me, arm3_3_me):      # the default interface of an ME-only FMU
        me = simulate_fmu(path, start_values=sv, relative_tolerance=RTOL_ME, output_interval=0.002)
        assert relerr(me["beta"], cs["beta"]) < 1e-6


@pytest.mark.parametrize("version", [2, 3])
def test_crashy_is_arm3_on_the_project_framework(version, tmp_path, instance):
    """crashy (healthy, crash_mode 0) is arm3's plant on fmu/c/fmi_instance.c: the same numbers as
    arm3's CS, the framework's checks and messages, its FMU state; ME is refused at build time."""
    crashy = build_test_fmu("crashy", version, tmp_path, interfaces=("cs",))
    arm3 = build_test_fmu("arm3", version, tmp_path)
    assert validate_fmu(str(crashy)) == []
    sv = {"u": 1.0, "tau": 0.02, "beta0": 0.1}
    a = simulate_fmu(arm3, fmi_type="CoSimulation", start_values=sv, output_interval=0.001)
    c = simulate_fmu(crashy, fmi_type="CoSimulation", start_values=sv, output_interval=0.001)
    for name in ("beta", "omega", "P"):
        assert np.array_equal(a[name], c[name]), name
    with pytest.raises(ValueError, match="subset of \\('cs',\\)"):
        build_test_fmu("crashy", version, tmp_path, interfaces=("me", "cs"))
    i = instance(crashy, "CoSimulation")
    f, vr = i.fmu, i.vr
    get, set_ = (f.getReal, f.setReal) if version == 2 else (f.getFloat64, f.setFloat64)
    i.expect_error(set_, [vr["tau"]], [0.0], match="tau must be > 0")
    i.expect_error(set_, [vr["beta"]], [1.0], match="not settable")
    i.expect_error(get, [99], match="unknown value reference 99")
    if version == 2:
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
    else:
        f.enterInitializationMode(startTime=0.0)
    f.exitInitializationMode()
    i.expect_error(set_, [vr["beta0"]], [1.0], match="fixed parameter")
    set_([vr["u"]], [1.0])
    f.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    state = f.getFMUstate() if version == 2 else f.getFMUState()
    f.doStep(currentCommunicationPoint=0.01, communicationStepSize=0.01)
    first = get([vr["beta"], vr["omega"], vr["P"]])
    (f.setFMUstate if version == 2 else f.setFMUState)(state)
    f.doStep(currentCommunicationPoint=0.01, communicationStepSize=0.01)
    assert get([vr["beta"], vr["omega"], vr["P"]]) == first and first[0] > 0
    (f.freeFMUstate if version == 2 else f.freeFMUState)(state)
    i.expect_error(f.doStep, 0.5, 0.01, match="does not match the FMU time")


def _initialized(inst, fmi2):
    if fmi2:
        inst.fmu.setupExperiment(startTime=0.0)
        inst.fmu.enterInitializationMode()
    else:
        inst.fmu.enterInitializationMode(startTime=0.0)
    inst.fmu.exitInitializationMode()
    return inst


def _raw_error(inst, fn, *args, match):
    """Calls the binary's fn directly (FMPy has no ME calls on a CS instance and vice versa)."""
    n = len(inst.messages)
    fn.restype = ctypes.c_int
    assert fn(ctypes.c_void_p(inst.fmu.component), *args) == 3          # fmi2Error == fmi3Error
    assert any(match in m for m in inst.messages[n:]), inst.messages[n:]


@pytest.mark.parametrize("name", ["arm3_2", "arm3_3"])
def test_arm3_one_binary_is_me_and_cs_per_instance(name, request, instance):
    """arm3 on the project's framework (FI_BOTH_INTERFACES): the interface is the instance's, so a
    Co-Simulation instance refuses the Model Exchange calls and a Model Exchange one doStep."""
    path = request.getfixturevalue(name)
    fmi2 = name.endswith("_2")
    cs = _initialized(instance(path, "CoSimulation"), fmi2)
    dll = cs.fmu.dll
    _raw_error(cs, dll.fmi2GetDerivatives if fmi2 else dll.fmi3GetContinuousStateDerivatives,
               (ctypes.c_double * 3)(), ctypes.c_size_t(3), match="not allowed for an instance of Co-Simulation")
    me = _initialized(instance(path, "ModelExchange"), fmi2)
    if fmi2:
        _raw_error(me, me.fmu.dll.fmi2DoStep, ctypes.c_double(0.0), ctypes.c_double(0.01), ctypes.c_int(1),
                   match="not allowed in event mode")
    else:
        _raw_error(me, me.fmu.dll.fmi3DoStep, ctypes.c_double(0.0), ctypes.c_double(0.01), ctypes.c_bool(True),
                   None, None, None, None, match="not allowed in event mode")


@pytest.mark.parametrize("name", ["static2", "static3"])
def test_static_refuses_a_discrete_input_in_continuous_time_mode(name, request, instance):
    """static on the project's framework: FI_DISCRETE_INPUT(ud) is refused in continuous-time mode
    (FMI), accepted in event mode; the continuous input u in both."""
    fmi2 = name.endswith("2")
    me = _initialized(instance(request.getfixturevalue(name), "ModelExchange"), fmi2)
    f, vr = me.fmu, me.vr
    set_, get = (f.setReal, f.getReal) if fmi2 else (f.setFloat64, f.getFloat64)
    set_([vr["ud"]], [2.0])
    f.enterContinuousTimeMode()
    set_([vr["u"]], [1.0])
    me.expect_error(set_, [vr["ud"]], [3.0], match="is a discrete input: set it in event mode")
    assert get([vr["y"], vr["yd"]]) == [2.5 * 1.0 + 0.5, 2.0]
    f.enterEventMode()
    set_([vr["ud"]], [3.0])
    assert get([vr["yd"]]) == [3.0]


@pytest.mark.parametrize("name", ["osc2", "osc3"])
def test_osc_approx_start_only_before_initialisation(name, request, instance):
    """osc on the project's framework: vel (initial="approx", FI_APPROX) is settable only before
    EnterInitializationMode, pos (initial="exact") up to ExitInitializationMode; the ME
    directional derivatives are the exact ones."""
    fmi2 = name.endswith("2")
    i = instance(request.getfixturevalue(name), "ModelExchange")
    f, vr = i.fmu, i.vr
    set_ = f.setReal if fmi2 else f.setFloat64
    set_([vr["vel"]], [0.5])
    if fmi2:
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
    else:
        f.enterInitializationMode(startTime=0.0)
    i.expect_error(set_, [vr["vel"]], [0.25], match='has initial="approx": set it before EnterInitializationMode')
    set_([vr["pos"]], [2.0])
    f.exitInitializationMode()
    i.expect_error(set_, [vr["pos"]], [1.0], match="set before ExitInitializationMode")
    dd = f.getDirectionalDerivative([vr["der(vel)"], vr["pos"]], [vr["pos"]], [1.0]) if fmi2 else \
        f.getDirectionalDerivative([vr["der(vel)"], vr["pos"]], [vr["pos"]], [1.0], 2)
    assert list(dd) == [-4.0, 1.0]                     # -w^2 with w = 2; d pos / d pos


# ------------------------------------------------------------------------------------------ linear

def test_linear_default_n2(linear3, linear3_me):
    sv = {"x0": [1.0, 0.0]}
    cs = simulate_fmu(linear3, fmi_type="CoSimulation", start_values=sv, stop_time=5.0)
    me = simulate_fmu(linear3_me, start_values=sv, relative_tolerance=RTOL_ME, stop_time=5.0)
    x1, x2 = oscillator_exact(cs["time"])
    assert cs["x"].shape == (len(cs), 2)
    assert relerr(cs["x"][:, 0], x1) < 1e-9 and relerr(cs["x"][:, 1], x2) < 1e-9
    assert relerr(me["x"][:, 0], x1) < 1e-6 and relerr(me["x"][:, 1], x2) < 1e-6
    assert np.allclose(cs["y"], cs["x"][:, 0], rtol=0, atol=1e-15)
    assert cs["y32"].dtype == np.float32 and np.array_equal(cs["y32"], cs["y"].astype(np.float32))
    # k32 (Float32) scales u, D is the feedthrough; Int32 / Boolean parameters are settable
    sv = {"u": 1.0, "k32": 2.0, "D": 0.5, "mode": 3, "flag": True}
    cs = simulate_fmu(linear3, fmi_type="CoSimulation", start_values=sv, stop_time=5.0)
    x1, _ = oscillator_exact(cs["time"])
    assert relerr(cs["y"], 0.5 * (1 - x1) + 0.5 * 2.0) < 1e-9       # x_ss = k32 u / 4 = 0.5


def test_linear_structural_n3(linear3):
    # companion form of (s + 1)(s + 2)(s + 3): x1 = 3 e^-t - 3 e^-2t + e^-3t from x0 = (1, 0, 0)
    sv = {"A": [0, 1, 0, 0, 0, 1, -6, -11, -6], "B": [0, 0, 1], "C": [1, 0, 0], "x0": [1, 0, 0]}
    for fmi_type in ("ModelExchange", "CoSimulation"):
        r = simulate_linear_n(linear3, 3, fmi_type, sv, stop_time=5.0, relative_tolerance=RTOL_ME)
        t = r["time"]
        assert r["x"].shape == (len(r), 3)
        ref = 3 * np.exp(-t) - 3 * np.exp(-2 * t) + np.exp(-3 * t)
        assert relerr(r["x"][:, 0], ref) < 1e-6
        assert relerr(r["y"], ref) < 1e-6


def test_linear_configuration_mode(linear3, instance):
    i = instance(linear3, "CoSimulation")
    f, vr = i.fmu, i.vr
    # n only in configuration mode, and within 1..8
    i.expect_error(f.setUInt64, [vr["n"]], [3], match="cannot be set in state Instantiated")
    f.enterConfigurationMode()
    i.expect_error(f.setUInt64, [vr["n"]], [9], match="n must be in 1..8")
    f.setUInt64([vr["n"]], [4])
    f.exitConfigurationMode()
    assert f.getUInt64([vr["n"]]) == [4]
    assert f.getFloat64([vr["A"]], nValues=16) == [0.0] * 16     # resized arrays start at zero
    f.setFloat64([vr["A"]], list(np.eye(4).ravel()))
    i.expect_error(f.getFloat64, [vr["A"]], 4, match="Expected nValues >= 16 but was 4")


# ------------------------------------------------------------------------------------------ errors

def test_errors_fmi3(linear3, ball3, instance):
    i = instance(linear3, "ModelExchange")
    f, vr = i.fmu, i.vr
    i.expect_error(f.getFloat64, [vr["A"]], 1, match="Expected nValues >= 4 but was 1")
    i.expect_error(f.setFloat64, [vr["B"]], [1.0, 2.0, 3.0], match="Expected nValues = 2 but was 3")
    i.expect_error(f.getFloat64, [99], match="unknown value reference 99")
    i.expect_error(f.getFloat64, [vr["k32"]], match="unknown value reference")      # k32 is Float32
    assert f.getFloat32([vr["k32"]]) == [1.0] and f.getInt32([vr["mode"]]) == [0]
    assert f.getBoolean([vr["flag"]]) == [False]
    f.enterInitializationMode()
    i.expect_error(f.setFloat64, [vr["u"]], [math.nan], match="not finite")
    f.exitInitializationMode()
    i.expect_error(f.setFloat64, [vr["x0"]], [1.0, 2.0], match="fixed parameter")
    i.expect_error(f.setInt32, [vr["mode"]], [1], match="fixed parameter")
    i.expect_error(f.setFloat64, [vr["y"]], [1.0], match="not settable")
    i.expect_error(f.getContinuousStates, (ctypes.c_double * 3)(), 3, match="Expected 2 values but was 3")
    assert f.getNumberOfContinuousStates() == 2 and f.getNumberOfEventIndicators() == 0
    # unimplemented functions exist and fail cleanly
    i.expect_error(f.getDirectionalDerivative, [vr["der(x)"]], [vr["x"]], [1.0, 0.0], 2,
                   match="not supported")
    j = instance(ball3, "CoSimulation")
    f, vr = j.fmu, j.vr
    f.enterInitializationMode(startTime=0.0)
    f.exitInitializationMode()
    j.expect_error(f.setFloat64, [vr["h0"]], [2.0], match="fixed parameter")
    f.setFloat64([vr["e"]], [0.5])                    # tunable: allowed in step mode
    f.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.6)
    assert f.getFloat64([vr["bounces"]]) == [1.0]
    j.expect_error(f.doStep, 0.0, 0.1, match="currentCommunicationPoint = 0 but the FMU is at 0.5999")
    state = f.getFMUState()
    j.expect_error(f.serializeFMUState, state, match="not supported")   # canSerializeFMUstate is false
    f.freeFMUState(state)
    f.terminate()
    f.reset()                                         # back to Instantiated with the start values
    assert f.getFloat64([vr["h"], vr["e"], vr["bounces"]]) == [1.0, 0.7, 0.0]


def test_errors_and_state_fmi2(ball2, instance):
    i = instance(ball2, "CoSimulation")
    f, vr = i.fmu, i.vr
    i.expect_error(f.getReal, [42], match="unknown value reference 42")
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    i.expect_error(f.setReal, [vr["a_in"]], [math.nan], match="not finite")
    f.exitInitializationMode()
    i.expect_error(f.setReal, [vr["h0"]], [2.0], match="fixed parameter")
    i.expect_error(f.setReal, [vr["h"]], [2.0], match="not settable")
    # FMU state: copy, step, restore, step again -> identical results
    for k in range(40):
        f.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
    state = f.getFMUstate()
    for k in range(40, 80):
        f.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
    first = f.getReal([vr["h"], vr["v"], vr["bounces"]])
    f.setFMUstate(state)
    assert f.getReal([vr["bounces"]]) == [0.0]
    for k in range(40, 80):
        f.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
    assert f.getReal([vr["h"], vr["v"], vr["bounces"]]) == first and first[2] == 1.0
    f.freeFMUstate(state)
    i.expect_error(f.getDirectionalDerivative, [vr["h"]], [vr["a_in"]], [1.0], match="not supported")
