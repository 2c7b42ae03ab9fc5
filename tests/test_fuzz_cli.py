"""Fuzz test (hypothesis) of scenario files, sweep files and command-line arguments (issue 14).

For every example: exit 0 (or 1 for a run that ends in a fault, with its results written), or a
one-line error with exit 2; never a traceback; bounded time; nothing changed outside the output
folder. Example counts are small so that the module runs in seconds.
"""
import math
import os
import time
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
import tomli_w  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from pneumo_cli.cli import main  # noqa: E402
from cosim.sweeps import SweepError, load_sweep  # noqa: E402

SETTINGS = dict(deadline=None, derandomize=True, suppress_health_check=list(HealthCheck), database=None)

EXTREME = st.sampled_from([0, -1, 1, 2, 1e-300, -1e300, 1e300, 1e15, math.inf, -math.inf, math.nan, 0.5, 3.7,
                           10**12, -(10**12), True, "x", "", [], [1, 2], {"a": 1}])
KEYS = ["duration", "seed", "noise_counts", "figure", "compare_nominal", "name",
        "rates.control_hz", "rates.fine_ratio", "sensor.counts_per_rev", "sensor.dac_bits", "sensor.delay",
        "sensor.encoder_mode", "controller.kind", "controller.order", "controller.forgetting",
        "controller.switch_time", "controller.u_limit", "controller.P0", "limits.p_min", "limits.p_max",
        "plant.stroke_counts", "plant.kind", "plant.output_limit", "plant.mapping.p_a", "plant.mapping.beta",
        "plant.parameters.kp", "plant.parameters.p_supply", "plant.parameters.m_arm", "plant.options.thermo",
        "analog.kp", "analog.v_sat", "outputs.decimation", "outputs.lattice_nmax", "outputs.identify_order",
        "reference.nominal", "reference.components", "typo_key", "controller.ordr"]
COMPONENT = st.fixed_dictionaries({"kind": st.sampled_from(["sine", "step", "ramp", "square", "nope"])},
                                  optional={"amplitude": EXTREME, "frequency": EXTREME, "start": EXTREME,
                                            "stop": EXTREME, "slope": EXTREME, "time": EXTREME})


def _set(doc, key, value):
    parts = key.split(".")
    d = doc
    for p in parts[:-1]:
        d = d.setdefault(p, {})
    d[parts[-1]] = value


def _value_for(key):
    if key == "reference.components":
        return st.lists(COMPONENT, max_size=2)
    return EXTREME


@st.composite
def scenario_docs(draw):
    doc = {"duration": 0.05, "controller": {"kind": "lead"}, "outputs": {"plots": False}}
    for key in draw(st.lists(st.sampled_from(KEYS), max_size=3, unique=True)):
        _set(doc, key, draw(_value_for(key)))
    return doc


def _toml_bytes(doc) -> bytes:
    try:
        return tomli_w.dumps(doc).encode()
    except Exception:  # noqa: BLE001 - nan/inf/None in places TOML cannot hold: write what we can
        return repr(doc).encode()


def _snapshot(root: Path, out: Path) -> dict:
    snap = {}
    for dirpath, _, files in os.walk(root):
        d = Path(dirpath)
        if d == out or out in d.parents or d.name.startswith(f".{out.name}."):
            continue
        for f in files:
            p = d / f
            snap[str(p)] = (p.stat().st_size, p.stat().st_mtime_ns)
    return snap


def _check(argv, tmp: Path, out: Path, capsys, limit_s=60.0, allow_fault=False):
    before = _snapshot(tmp, out)
    t0 = time.perf_counter()
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse usage errors
        rc = exc.code
    dt = time.perf_counter() - t0
    cap = capsys.readouterr()
    err = [ln for ln in cap.err.splitlines() if ln.strip() and not ln.startswith("warning:")]
    assert "Traceback" not in cap.err + cap.out, (argv, cap.err)
    assert dt < limit_s, (argv, dt)
    if rc == 2 and not err and "usage:" in cap.out:
        pass  # no command: the help
    elif rc == 2:
        assert len(err) == 1 and "error:" in err[0], (argv, cap.err)
    elif rc == 1 and allow_fault:
        assert not err and (out / "summary.json").exists(), (argv, cap.err)
    else:
        assert rc == 0, (argv, rc, cap.err)
    assert _snapshot(tmp, out) == before, argv
    return rc


@settings(max_examples=40, **SETTINGS)
@given(doc=scenario_docs())
def test_fuzz_scenario_files(doc, tmp_path_factory, capsys):
    tmp = tmp_path_factory.mktemp("fz")
    f = tmp / "s.toml"
    f.write_bytes(_toml_bytes(doc))
    out = tmp / "out"
    _check(["run", str(f), "--out", str(out), "--no-progress"], tmp, out, capsys, allow_fault=True)


@settings(max_examples=15, **SETTINGS)
@given(data=st.binary(max_size=200))
def test_fuzz_random_bytes_as_scenario_and_params(data, tmp_path_factory, capsys):
    tmp = tmp_path_factory.mktemp("fb")
    f = tmp / "s.toml"
    f.write_bytes(data)
    out = tmp / "out"
    _check(["run", str(f), "--out", str(out), "--no-progress"], tmp, out, capsys, allow_fault=True)
    _check(["params", "--params", str(f)], tmp, out, capsys)


SWEEP_VALUE = st.one_of(EXTREME, st.lists(EXTREME, max_size=3),
                        st.fixed_dictionaries({}, optional={"low": EXTREME, "high": EXTREME, "log": EXTREME,
                                                            "choices": st.lists(EXTREME, max_size=2)}))


@st.composite
def sweep_docs(draw):
    doc = {}
    if draw(st.booleans()):
        doc["scenario"] = draw(st.sampled_from(["paper-fig7", "nope", 3, "", {"duration": 1.0}]))
    for table in draw(st.lists(st.sampled_from(["base", "grid", "random", "outputs", "extra"]), max_size=3,
                               unique=True)):
        entries = {}
        for key in draw(st.lists(st.sampled_from(KEYS + ["n", "seed", "params", "case_results"]),
                                 max_size=2, unique=True)):
            entries[key] = draw(SWEEP_VALUE)
        if table == "random" and draw(st.booleans()):
            entries["params"] = {draw(st.sampled_from(KEYS)): draw(SWEEP_VALUE)}
        doc[table] = entries
    return doc


@settings(max_examples=40, **SETTINGS)
@given(doc=sweep_docs())
def test_fuzz_sweep_files(doc, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fs")
    f = tmp / "sw.toml"
    f.write_bytes(_toml_bytes(doc))
    t0 = time.perf_counter()
    try:
        sw = load_sweep(f)
    except SweepError as exc:
        assert "\n" not in str(exc) and str(exc).strip()
    else:
        assert 1 <= len(sw["cases"]) <= 10_000
    assert time.perf_counter() - t0 < 20


NUM = st.sampled_from(["0", "-1", "1", "100", "600", "1100", "1e15", "-1e300", "nan", "inf", "-inf", "x", "",
                       "50", "1e-9"])


@st.composite
def argvs(draw):
    kind = draw(st.sampled_from(["lin-beta", "lin-sweep", "study", "sweep-plot", "fmu", "params", "garbage"]))
    if kind == "lin-beta":
        return ["linearize", "--beta", draw(NUM)] + draw(st.sampled_from([[], ["--json"]]))
    if kind == "lin-sweep":
        return ["linearize", "--sweep", ":".join(draw(st.lists(NUM, min_size=1, max_size=4)))]
    if kind == "study":
        return ["study", "linearise", "--from", draw(NUM), "--to", draw(NUM), "--step", draw(NUM),
                "--no-lattice", "--out", "{out}"]
    if kind == "sweep-plot":
        return ["sweep-plot", "{tmp}/t.csv", "--x", draw(st.sampled_from(["x", "nope", "message"])),
                "--metric", draw(st.sampled_from(["rms", "message", "status", "x", ""])), "--out", "{out}/p.png"]
    if kind == "fmu":
        return ["fmu", draw(st.sampled_from(["info", "simulate", "nope"])), "{tmp}/t.csv", "--out", "{out}/s.csv"]
    if kind == "params":
        return ["params", "--out", draw(st.sampled_from(["{tmp}/t.csv", "{out}/p.toml", "{tmp}", ""]))]
    return draw(st.lists(st.sampled_from(["run", "sweep", "--out", "", "-x", "--force", "nan", "{tmp}"]),
                         max_size=4))


@settings(max_examples=40, **SETTINGS)
@given(argv=argvs())
def test_fuzz_cli_arguments(argv, tmp_path_factory, capsys, monkeypatch):
    tmp = tmp_path_factory.mktemp("fa")
    monkeypatch.chdir(tmp)
    (tmp / "t.csv").write_text("case,param:x,status,message,rms\na,1,ok,,2.0\nb,2,ok,hi,3.0\n")
    out = tmp / "out"
    argv = [a.replace("{tmp}", str(tmp)).replace("{out}", str(out)) for a in argv]
    _check(argv, tmp, out, capsys)


@settings(max_examples=10, **SETTINGS)
@given(timeout=st.one_of(st.none(), NUM), isolate=st.sampled_from([None, "auto", "always", "never", "x"]))
def test_fuzz_run_isolation_options(timeout, isolate, tmp_path_factory, capsys):
    """``--timeout`` / ``--isolate`` (issue 21): a result (0, or 1 for a fault such as a timeout that
    came first) or a one-line error; no child process or temporary folder left."""
    tmp = tmp_path_factory.mktemp("fi")
    f = tmp / "s.toml"
    f.write_bytes(_toml_bytes({"duration": 0.2, "controller": {"kind": "lead"}, "outputs": {"plots": False}}))
    out = tmp / "out"
    argv = ["run", str(f), "--out", str(out), "--no-progress"]
    argv += ["--timeout", timeout] if timeout is not None else []
    argv += ["--isolate", isolate] if isolate is not None else []
    _check(argv, tmp, out, capsys, allow_fault=True)
