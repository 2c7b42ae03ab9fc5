"""Reliability under careless and hostile use (issue 14): one test per class of failure.

Mislabelled sweep results on resume, unbounded inputs, tracebacks, silent acceptance, data loss,
messages, crashes (FMU lifetime, temporary folders) and exit codes.
"""
import json
import os
import signal
import stat
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pneumo_cli.cli import main
from cosim.scenario import ScenarioError, scenario_from_dict
from cosim.sweeps import SweepError, parse_sweep, run_sweep

ROOT = Path(__file__).resolve().parents[1]
PNEUMO = Path(sys.executable).with_name("pneumo")
QUICK = {"duration": 0.2, "controller": {"kind": "lead"}, "outputs": {"plots": False}}


def _toml(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text))
    return path


def _one_line_error(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("warning:")]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


# ------------------------------------------------------------------ mislabelled results on resume
def test_sweep_case_identity_is_the_full_configuration(tmp_path):
    base = {"duration": 0.3, "outputs.plots": False, "controller.kind": "lead"}
    sw = parse_sweep({"scenario": "paper-fig7", "base": dict(base), "grid": {"reference.nominal": [500.0]}})
    out = tmp_path / "sw"
    r1 = run_sweep(sw, out, workers=1, progress=False)
    assert r1["ran"] == 1
    assert run_sweep(sw, out, workers=1, progress=False)["skipped"] == 1  # same configuration: resumed
    # the same grid with another [base]: the old row must not be reported for the new settings
    sw2 = parse_sweep({"scenario": "paper-fig7", "base": dict(base, duration=0.4),
                       "grid": {"reference.nominal": [500.0]}})
    r2 = run_sweep(sw2, out, workers=1, progress=False)
    assert r2["ran"] == 1 and r2["skipped"] == 0 and r2["stale"] == 1
    df = pd.read_parquet(out / "sweep.parquet")
    assert len(df) == 1
    row = json.loads(next((out / "cases").glob("*.json")).read_text())
    assert row["case"] == df["case"][0]
    assert list((out / "cases" / "stale").glob("*.json"))  # the earlier result is kept aside
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["scenario"]["duration"] == 0.4 and doc["case_ids"] == list(df["case"])


def test_retry_failed_reruns_only_failed_cases(tmp_path):
    sw = parse_sweep({"scenario": "paper-fig7", "base": {"duration": 0.2, "outputs.plots": False,
                                                         "controller.kind": "lead"},
                      "grid": {"reference.nominal": [500.0]}})
    out = tmp_path / "sw"
    run_sweep(sw, out, workers=1, progress=False)
    f = next((out / "cases").glob("*.json"))
    row = json.loads(f.read_text())
    row.update(status="error", message="RuntimeError: simulated failure")
    f.write_text(json.dumps(row))
    assert run_sweep(sw, out, workers=1, progress=False)["ran"] == 0
    res = run_sweep(sw, out, workers=1, progress=False, retry_failed=True)
    assert res["ran"] == 1 and res["failed"] == 0
    assert json.loads(f.read_text())["status"] == "ok"


# ------------------------------------------------------------------ unbounded inputs
@pytest.mark.parametrize("doc, fragment", [
    ({"duration": float("inf")}, "duration: must be a finite number"),
    ({"duration": 1e9}, "less than or equal to 100000"),
    ({"duration": 1e5, "rates": {"control_hz": 1000}}, "the limit is 5000000"),
    ({"rates": {"fine_ratio": 10**9}}, "rates.fine_ratio"),
    ({"duration": 2e4, "rates": {"fine_ratio": 10000}}, "plant steps; the limit"),
    ({"plant": {"parameters": {"kp": float("nan")}}}, "finite"),
])
def test_sizes_are_bounded_with_the_limit_in_the_message(doc, fragment):
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(doc)
    assert fragment in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("doc, fragment", [
    ({"scenario": "paper-fig7", "random": {"n": 10**6, "params": {"seed": {"choices": [1, 2]}}}},
     "the limit is 10000"),
    ({"scenario": "paper-fig7", "grid": {"seed": list(range(200)), "reference.nominal": list(range(100))}},
     "20000 cases"),
    ({"scenario": "paper-fig7", "random": {"n": 2, "params": {"duration": {"low": 1.0, "high": float("inf")}}}},
     "finite numbers"),
    ({"scenario": "paper-fig7", "random": {"n": 2, "seed": -1, "params": {"seed": {"choices": [1]}}}},
     "random.seed"),
    ({"scenario": "paper-fig7", "base": {"duration": float("inf")}}, "duration"),
])
def test_sweep_sizes_are_bounded(doc, fragment):
    t0 = time.perf_counter()
    with pytest.raises(SweepError) as exc:
        parse_sweep(doc)
    assert fragment in str(exc.value)
    assert time.perf_counter() - t0 < 5


@pytest.mark.parametrize("argv, fragment", [
    (["linearize", "--sweep", "0:1e15:1"], "the limit is"),
    (["linearize", "--sweep", "nan:1:1"], "finite"),
    (["linearize", "--beta", "nan"], "finite"),
    (["study", "linearise", "--to", "1e15", "--out", "{tmp}/st"], "the limit is"),
    (["study", "linearise", "--step", "inf", "--out", "{tmp}/st"], "finite"),
    (["sweep", "{tmp}/none.toml", "--out", "{tmp}/o", "--workers", "100000"], "--workers"),
])
def test_cli_ranges_are_bounded(argv, fragment, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    assert fragment in _one_line_error(capsys.readouterr().err)


def _wait_for(path: Path, timeout: float) -> None:
    t0 = time.time()
    while not path.exists() and time.time() - t0 < timeout:
        time.sleep(0.1)


def test_ctrl_c_ends_a_huge_fine_ratio_run_within_a_second_with_partial_results(tmp_path):
    sc = _toml(tmp_path / "long.toml", """
        name = "long"
        duration = 2000.0
        [rates]
        fine_ratio = 10000
        [controller]
        kind = "lead"
        [outputs]
        plots = false
    """)
    out = tmp_path / "out"
    p = subprocess.Popen([str(PNEUMO), "run", str(sc), "--out", str(out), "--no-progress"], cwd=tmp_path,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # the run has started once its hidden work folder holds the FMU log
    t0 = time.time()
    while time.time() - t0 < 60 and not list(tmp_path.glob(".out.partial-*/fmu.log")):
        time.sleep(0.1)
    time.sleep(1.5)
    t_sig = time.time()
    p.send_signal(signal.SIGINT)
    try:
        _, err = p.communicate(timeout=30)
    finally:
        p.kill()
    assert p.returncode == 130, err
    assert time.time() - t_sig < 5  # the fine loop returned to Python (writing the results included)
    assert "interrupted" in _one_line_error(err)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert len((out / "results.csv").read_text().splitlines()) > 2


# ------------------------------------------------------------------ tracebacks
def test_unexpected_error_gives_one_line_and_a_log_file(tmp_path, monkeypatch, capsys):
    import pneumo_cli.commands.scenarios as cmd

    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path / "cache"))

    def boom(args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(cmd, "run", boom)
    import pneumo_cli.cli

    parser_build = pneumo_cli.cli.build_parser

    def patched(**kw):
        p = parser_build(**kw)
        p._subparsers._group_actions[0].choices["scenarios"].set_defaults(func=boom)
        return p

    monkeypatch.setattr(pneumo_cli.cli, "build_parser", patched)
    assert main(["scenarios"]) == 1
    line = _one_line_error(capsys.readouterr().err)
    assert "RuntimeError: a bug" in line
    log = Path(line.split("traceback in ")[1].split(";")[0])
    assert "Traceback" in log.read_text() and "a bug" in log.read_text()


@pytest.mark.parametrize("argv_metric", ["message", "status"])
def test_sweep_plot_of_a_non_numeric_metric_is_an_error(tmp_path, capsys, argv_metric):
    pd.DataFrame({"case": ["a", "b"], "param:x": [1.0, 2.0], "status": ["ok", "ok"],
                  "message": ["", "x"]}).to_csv(tmp_path / "t.csv", index=False)
    rc = main(["sweep-plot", str(tmp_path / "t.csv"), "--x", "x", "--metric", argv_metric,
               "--out", str(tmp_path / "p.png")])
    assert rc == 2
    assert "not a numeric column" in _one_line_error(capsys.readouterr().err)


# ------------------------------------------------------------------ silent acceptance
@pytest.mark.parametrize("text, fragment", [
    ("", "is empty"),
    ('duration = 0.2\n[plant.mapping]\np_a = "pa_typo"\n', "plant.mapping.p_a = 'pa_typo'"),
    ("duration = 0.2\n[plant]\nstroke_counts = [1000, 100]\n", "stroke_counts"),
    ("duration = 0.2\n[limits]\np_max = -5\n", "limits.p_max"),
    ("duration = 0.2\n[limits]\np_min = 5e5\np_max = 4e5\n", "p_max = 400000 Pa must be above"),
])
def test_contradictions_and_typos_are_errors(tmp_path, capsys, text, fragment):
    f = tmp_path / "s.toml"
    f.write_text(text)
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    assert fragment in _one_line_error(capsys.readouterr().err)
    assert not (tmp_path / "o").exists()


def test_empty_out_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for argv in (["run", "paper-fig7", "--out", ""], ["params", "--out", ""], ["export-modelica", "--out", ""]):
        assert main(argv) == 2
        assert "--out ''" in _one_line_error(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ data loss
@pytest.mark.parametrize("argv", [["params"], ["export-modelica"]])
def test_existing_files_are_overwritten_only_with_force(tmp_path, capsys, argv):
    f = tmp_path / ("p.toml" if argv == ["params"] else "m.mo")
    f.write_text("keep me\n")
    assert main(argv + ["--out", str(f)]) == 2
    assert "--force" in _one_line_error(capsys.readouterr().err)
    assert f.read_text() == "keep me\n"
    assert main(argv + ["--out", str(f), "--force"]) == 0
    assert f.read_text() != "keep me\n"


def test_files_get_the_users_umask(tmp_path):
    from common.atomic import atomic_write_text

    old = os.umask(0o022)
    try:
        p = atomic_write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(p.stat().st_mode) == 0o644


def test_run_folder_is_replaced_as_a_whole_and_kept_on_a_failed_setup(tmp_path, capsys):
    out = tmp_path / "o"
    doc = dict(QUICK, name="a")
    from cosim.runner import run_to_dir

    run_to_dir(scenario_from_dict(dict(doc, outputs={"plots": True})), out)
    assert (out / "tracking.png").exists()
    run_to_dir(scenario_from_dict(doc), out)  # no plots this time: none of the old ones may remain
    assert not list(out.glob("*.png")) and (out / "results.csv").exists()
    before = (out / "results.csv").read_bytes()
    bad = dict(doc, plant={"mapping": {"beta": "nope"}})
    with pytest.raises(ValueError, match="plant.mapping.beta"):
        run_to_dir(scenario_from_dict(bad), out)
    assert (out / "results.csv").read_bytes() == before
    assert not list(tmp_path.glob(".o.*"))  # no hidden work folders left
    # a folder of other data is never replaced
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="was not written by 'pneumo run'"):
        run_to_dir(scenario_from_dict(doc), tmp_path / "data")
    assert (tmp_path / "data" / "notes.txt").read_text() == "mine"


# ------------------------------------------------------------------ messages
def test_non_utf8_and_folder_targets_name_the_real_file(tmp_path, capsys):
    f = tmp_path / "latin.toml"
    f.write_bytes(b"name = \"\xe9t\xe9\"\n")
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert str(f) in line and "UTF-8" in line
    assert main(["params", "--params", str(f)]) == 2
    assert str(f) in _one_line_error(capsys.readouterr().err)
    assert main(["params", "--out", str(tmp_path), "--force"]) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert ".tmp" not in line and str(tmp_path) in line


def test_pydantic_errors_are_one_line(tmp_path, capsys):
    f = _toml(tmp_path / "s.toml", 'durtion = 1\nduration = "a"\n[outputs]\ndecimation = 0\n')
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert "durtion" in line and "duration" in line and "outputs.decimation" in line


# ------------------------------------------------------------------ crashes
CRASH_SCRIPT = r"""
import gc, json, os, sys, tempfile
from pathlib import Path
from cosim.runner import run_to_dir
from cosim.scenario import scenario_from_dict
from fmu.loader import FmuPlant

fmu, out, n = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3])
doc = {"name": "failing", "duration": 1.0,
       "plant": {"kind": "fmu", "fmu": fmu, "parameters": {"J": 1.0, "fail_time": 0.05},
                 "mapping": {"input": "u", "input_kind": "command", "dp": "", "p_a": "", "p_b": ""}},
       "reference": {"nominal": 0.0},
       "controller": {"kind": "lead", "lead": {"K": 0.01, "z0": 0.9, "p0": 0.5}},
       "rates": {"fine_ratio": 2}, "outputs": {"plots": False}}
other = FmuPlant.open(fmu)   # an instance that stays alive while others come and go
other.setup()
for i in range(n):
    s = run_to_dir(scenario_from_dict(doc), out / f"r{i}", isolate="never")  # the in-process FMU lifetime
    assert s["status"] == "fault", s
    gc.collect()
    if i == n // 2:
        import matplotlib.pyplot  # noqa: F401 - the import that used to crash during collection
io = other.bind(["u"], ["beta"])
for k in range(200):
    try:
        io.step(0.01, 0.0)   # fails at fail_time: the FMU logs through the process-wide logger
    except Exception:
        break
other.close()
gc.collect()
print("done", len(list(Path(tempfile.gettempdir()).glob("pneumo_fmu_*"))))
"""


@pytest.fixture(scope="module")
def failing_fmu(tmp_path_factory):
    from pythonfmu_build import RESOURCES, build_pythonfmu

    return build_pythonfmu(RESOURCES / "failing_plant.py", tmp_path_factory.mktemp("failing"))


def test_fmi2_log_messages_reach_their_instance_after_another_is_freed(fmu_cs2):
    """FMPy's logger proxy has one static logger: with a logger per instance it pointed at the freed
    logger of the last instance created, and a live FMU that logged called freed memory."""
    import ctypes
    import gc

    from fmu.errors import FmuCallError
    from fmu.loader import FmuPlant

    a = FmuPlant.open(fmu_cs2)
    try:
        a.setup()
        b = FmuPlant.open(fmu_cs2)
        b.setup()
        b.close()
        del b
        gc.collect()
        churn = [ctypes.CFUNCTYPE(None)(lambda: None) for _ in range(1000)]  # reuse freed thunks
        with pytest.raises(FmuCallError) as exc:
            a.set({"solver_rtol": -1.0})
        del churn
        assert "solver_rtol" in (a.log.last_error or "")
        assert "FMU log: " in str(exc.value)
    finally:
        a.close()


def test_failing_fmu_many_times_never_crashes_and_leaves_no_folders(failing_fmu, tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    script = tmp_path / "crash.py"
    script.write_text(CRASH_SCRIPT)
    env = dict(os.environ, PYTHONFAULTHANDLER="1", TMPDIR=str(tmp), PYTHONPATH=str(ROOT))
    for _ in range(2):
        r = subprocess.run([sys.executable, str(script), str(failing_fmu), str(tmp_path / "runs"), "12"],
                           capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
        assert r.returncode == 0, r.stderr[-3000:]
        assert "Fatal Python error" not in r.stderr
        assert r.stdout.strip().endswith("done 0"), r.stdout
    assert not list(tmp.glob("pneumo_fmu_*"))


def test_sigterm_removes_extracted_fmu_folders_and_keeps_partial_results(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    sc = _toml(tmp_path / "long.toml", """
        name = "long"
        duration = 600.0
        [controller]
        kind = "lead"
        [outputs]
        plots = false
    """)
    env = dict(os.environ, TMPDIR=str(tmp))
    p = subprocess.Popen([str(PNEUMO), "run", str(sc), "--out", str(tmp_path / "o"), "--no-progress"],
                         cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while time.time() - t0 < 60 and not list(tmp.glob("pneumo_fmu_*")):
        time.sleep(0.1)
    assert list(tmp.glob("pneumo_fmu_*"))
    time.sleep(1.0)
    p.send_signal(signal.SIGTERM)
    try:
        _, err = p.communicate(timeout=30)
    finally:
        p.kill()
    assert p.returncode == 143, err
    assert "Traceback" not in err
    assert not list(tmp.glob("pneumo_fmu_*"))
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["status"] == "interrupted"


# ------------------------------------------------------------------ exit codes
def test_interrupted_sweep_stops_quietly(tmp_path):
    sw = _toml(tmp_path / "sw.toml", """
        scenario = "paper-fig7"
        [base]
        duration = 1200.0
        "outputs.plots" = false
        [grid]
        "reference.nominal" = [400, 500, 600, 700]
    """)
    out = tmp_path / "o"
    p = subprocess.Popen([str(PNEUMO), "sweep", str(sw), "--out", str(out), "--workers", "2", "--no-progress"],
                         cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(out / "sweep.json", 60)
    time.sleep(6)
    p.send_signal(signal.SIGINT)
    try:
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) <= 3, err
    assert "interrupted" in lines[-1] and "resume" in lines[-1]


def test_dask_dashboard_is_off_unless_asked():
    from cosim.sweeps import _start_local_cluster

    cluster = _start_local_cluster(1, None)
    try:
        sched = cluster.scheduler
        addrs = [s.getsockname() for s in sched.http_server._sockets.values()]
        assert all(a[0] == "127.0.0.1" and a[1] != 8787 for a in addrs), addrs
        import urllib.request

        with pytest.raises(Exception):
            urllib.request.urlopen(f"http://127.0.0.1:{addrs[0][1]}/status", timeout=5)
    finally:
        cluster.close()


# ------------------------------------------------------------------ plants that crash or hang (issue 21)
CRASHES = {1: "SIGSEGV", 2: "SIGABRT", 4: "exited with code 3"}


def _crashy_doc(fmu, mode, crash_time=0.3, duration=1.0):
    return {"name": "crashy", "duration": duration,
            "plant": {"kind": "fmu", "fmu": str(fmu), "parameters": {"crash_mode": mode, "crash_time": crash_time},
                      "mapping": {"input": "u", "input_kind": "command", "beta": "beta", "dp": "",
                                  "p_a": "", "p_b": ""}},
            "reference": {"nominal": 0.0},
            "controller": {"kind": "lead", "lead": {"K": 0.01, "z0": 0.9, "p0": 0.5}},
            "rates": {"fine_ratio": 2}, "outputs": {"plots": False}}


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """TMPDIR of this process (and so of its children) in tmp_path: leftovers are visible."""
    import tempfile

    d = tmp_path / "tmp"
    d.mkdir()
    monkeypatch.setenv("TMPDIR", str(d))
    monkeypatch.setattr(tempfile, "tempdir", str(d))
    return d


@pytest.mark.parametrize("mode", sorted(CRASHES))
def test_a_plant_that_kills_its_process_is_a_fault_with_results(crashy2, tmp_path, private_tmp, mode):
    from cosim.runner import run_to_dir

    out = tmp_path / "o"
    summary = run_to_dir(scenario_from_dict(_crashy_doc(crashy2, mode)), out)
    assert summary["status"] == "fault"
    assert CRASHES[mode] in summary["message"]
    # the rows up to the crash (controller instants before t = 0.3 s) are kept
    rows = pd.read_csv(out / "results.csv")
    assert 0.25 < rows["t_s"].iloc[-1] <= 0.3
    assert summary["fault_time_s"] == pytest.approx(rows["t_s"].iloc[-1])
    assert json.loads((out / "summary.json").read_text())["status"] == "fault"
    assert not list(private_tmp.iterdir())          # no extracted FMU, no row file
    assert not list(tmp_path.glob(".o.*"))          # no work folder


def test_the_healthy_plant_gives_the_same_numbers_in_a_child_and_in_process(crashy2, tmp_path):
    from cosim.runner import run_to_dir

    doc = _crashy_doc(crashy2, 0)
    a = run_to_dir(scenario_from_dict(doc), tmp_path / "child", isolate="always")
    b = run_to_dir(scenario_from_dict(doc), tmp_path / "here", isolate="never")
    assert a["status"] == b["status"] == "ok"
    assert (tmp_path / "child" / "results.csv").read_bytes() == (tmp_path / "here" / "results.csv").read_bytes()


def test_a_plant_blocked_in_c_is_stopped_by_the_timeout(crashy2, tmp_path, private_tmp, capsys):
    f = tmp_path / "s.toml"
    import tomli_w

    f.write_bytes(tomli_w.dumps(_crashy_doc(crashy2, 3)).encode())
    t0 = time.monotonic()
    # the limit counts the child's start-up (about 1 s on a loaded machine): 3 s leaves a margin
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--timeout", "3", "--no-progress"]) == 1
    assert time.monotonic() - t0 < 30
    out = capsys.readouterr().out
    assert "fault (timeout" in out
    assert pd.read_csv(tmp_path / "o" / "results.csv")["t_s"].iloc[-1] > 0.25
    assert not list(private_tmp.iterdir())


def test_timeout_in_process_is_refused(crashy2):
    from cosim.isolation import use_child

    sc = scenario_from_dict(_crashy_doc(crashy2, 0))
    with pytest.raises(ValueError, match="--isolate never"):
        use_child(sc, "never", 5.0)
    assert use_child(sc, "auto", None)                  # a third-party FMU
    assert not use_child(scenario_from_dict(QUICK), "auto", None)   # the built-in plant
    assert use_child(scenario_from_dict(QUICK), "auto", 10.0)


def _cli(*args):
    return [sys.executable, "-m", "pneumo_cli.cli", *args]


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_two_signals_stop_a_blocked_plant_and_keep_its_results(crashy2, tmp_path, sig, code):
    import tomli_w

    f = tmp_path / "s.toml"
    f.write_bytes(tomli_w.dumps(_crashy_doc(crashy2, 3)).encode())
    env = dict(os.environ, PYTHONPATH=str(ROOT), TMPDIR=str(tmp_path))
    p = subprocess.Popen(_cli("run", str(f), "--out", str(tmp_path / "o"), "--no-progress"), cwd=tmp_path, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_glob(tmp_path, "pneumo_child_*/rows.f64", 60)
    time.sleep(1.0)
    p.send_signal(sig)
    time.sleep(0.2)
    p.send_signal(sig)
    try:
        _, err = p.communicate(timeout=30)
    finally:
        p.kill()
    assert p.returncode == code, err
    assert _one_line_error(err).startswith("pneumo run: interrupted; partial results in")
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["samples"] > 20
    assert not list(tmp_path.glob("pneumo_*"))


def _wait_for_glob(folder: Path, pattern: str, timeout: float) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout and not list(folder.glob(pattern)):
        time.sleep(0.05)
    assert list(folder.glob(pattern)), pattern


def test_sweep_records_crashing_and_hanging_cases_once_and_resumes(crashy2, tmp_path):
    """The limit (3 s) counts the child's start-up (about 1 s on a loaded 2-core machine): the healthy
    0.3 s case has a margin."""
    import tomli_w

    sc = tmp_path / "s.toml"
    sc.write_bytes(tomli_w.dumps(_crashy_doc(crashy2, 0)).encode())
    sw = _toml(tmp_path / "sw.toml", f"""
        scenario = "{sc}"
        [base]
        timeout = 3
        [grid]
        "plant.parameters.crash_mode" = [0, 1, 3]
    """)
    from cosim.sweeps import load_sweep

    res = run_sweep(load_sweep(sw), tmp_path / "o", workers=2, progress=False)
    assert res["ran"] == 3 and res["failed"] == 2
    table = pd.read_csv(tmp_path / "o" / "sweep.csv").set_index("param:plant.parameters.crash_mode")
    assert table.loc[0, "status"] == "ok"
    assert table.loc[1, "status"] == "fault" and "SIGSEGV" in table.loc[1, "message"]
    assert table.loc[3, "status"] == "fault" and "timeout" in table.loc[3, "message"]
    again = run_sweep(load_sweep(sw), tmp_path / "o", workers=2, progress=False)
    assert again["ran"] == 0 and again["skipped"] == 3


# ------------------------------------------------------------------ folders that hold the user's files (issue 21)
@pytest.mark.parametrize("files", [{"results.csv": "mine"}, {"notes.json": "{}", "a.png": "x", "b.log": ""},
                                   {".hidden": "x"}, {"sub/results.csv": "x"}])
def test_a_folder_the_tool_did_not_write_is_never_replaced(tmp_path, files):
    from cosim.runner import run_to_dir

    d = tmp_path / "data"
    for name, text in files.items():
        (d / name).parent.mkdir(parents=True, exist_ok=True)
        (d / name).write_text(text)
    with pytest.raises(ValueError, match="was not written by 'pneumo run'"):
        run_to_dir(scenario_from_dict(QUICK), d)
    link = tmp_path / "link"
    link.symlink_to(d)
    with pytest.raises(ValueError, match="was not written by 'pneumo run'"):
        run_to_dir(scenario_from_dict(QUICK), link)
    for name, text in files.items():
        assert (d / name).read_text() == text
    # the tool's own folder (marker) is replaced by the next run
    run_to_dir(scenario_from_dict(QUICK), tmp_path / "o")
    assert (tmp_path / "o" / ".pneumo-run").is_file()
    run_to_dir(scenario_from_dict(QUICK), tmp_path / "o")


def test_an_output_equal_to_an_input_is_refused(tmp_path, capsys):
    csv = tmp_path / "d.csv"
    csv.write_text("u,y\n1,2\n")
    before = csv.read_bytes()
    link = tmp_path / "same.csv"
    link.symlink_to(csv)
    for argv in (["identify", str(csv), "--input", "u", "--output", "y", "--order", "1", "--plot", str(csv)],
                 ["sweep-plot", str(csv), "--x", "u", "--metric", "y", "--out", str(link)],
                 ["fmu", "simulate", str(csv), "--out", str(csv)],
                 ["export-modelica", "--params", str(csv), "--out", str(csv), "--force"]):
        assert main(argv) == 2, argv
        assert "is the input" in _one_line_error(capsys.readouterr().err), argv
        assert csv.read_bytes() == before


def test_build_fmu_overwrites_only_with_force(tmp_path, capsys):
    f = tmp_path / "existing.fmu"
    f.write_text("mine")
    assert main(["build-fmu", "--out", str(f)]) == 2
    assert "--force" in _one_line_error(capsys.readouterr().err)
    assert f.read_text() == "mine"


def _force_cases(tmp_path, crashy2):
    """``(argv, the output file that exists)`` for every command that writes a file named by an option."""
    rng = np.random.default_rng(1)
    u = rng.standard_normal(300)
    y = np.convolve(u, [0.0, 0.5, 0.3])[:300]
    pd.DataFrame({"u": u, "y": y}).to_csv(tmp_path / "d.csv", index=False)
    pd.DataFrame({"case": ["a", "b"], "param:x": [1.0, 2.0], "status": ["ok", "ok"],
                  "rms": [1.0, 2.0]}).to_csv(tmp_path / "t.csv", index=False)
    ident = ["identify", str(tmp_path / "d.csv"), "--input", "u", "--output", "y", "--order", "2"]
    fmu = ["fmu", "simulate", str(crashy2), "--stop-time", "0.05", "--isolate", "never"]
    return [
        (ident + ["--plot", str(tmp_path / "i.png")], tmp_path / "i.png"),
        (ident + ["--plot", str(tmp_path / "j.png")], tmp_path / "j_lattice.png"),
        (ident + ["--plot", str(tmp_path / "k.png")], tmp_path / "k_theta_history.csv"),
        (ident + ["--history", str(tmp_path / "h.csv")], tmp_path / "h.csv"),
        (["linearize", "--sweep", "300:900:300", "--plot", str(tmp_path / "l.png")], tmp_path / "l.png"),
        (["sweep-plot", str(tmp_path / "t.csv"), "--x", "x", "--metric", "rms", "--out", str(tmp_path / "s.png")],
         tmp_path / "s.png"),
        (fmu + ["--out", str(tmp_path / "r.csv")], tmp_path / "r.csv"),
        (fmu + ["--out", str(tmp_path / "r2.csv"), "--plot", str(tmp_path / "r2.png")], tmp_path / "r2.png"),
    ]


def test_every_file_output_is_overwritten_only_with_force(tmp_path, capsys, crashy2):
    """identify --plot/--history, linearize --plot, sweep-plot --out, fmu simulate --out/--plot: an
    existing file is refused with one line naming it and --force (and left alone); with --force the
    command writes it; a command whose outputs are new needs no --force."""
    for argv, existing in _force_cases(tmp_path, crashy2):
        assert main(argv) == 0, argv
        capsys.readouterr()
        for p in tmp_path.iterdir():
            if p.suffix in (".png", ".csv") and p.name not in ("d.csv", "t.csv") and p != existing:
                p.unlink()
        existing.write_text("keep me\n")
        assert main(argv) == 2, argv
        line = _one_line_error(capsys.readouterr().err)
        assert str(existing) in line and "--force" in line, (argv, line)
        assert existing.read_text() == "keep me\n"
        assert main(argv + ["--force"]) == 0, argv
        capsys.readouterr()
        assert existing.read_bytes() != b"keep me\n"


# ------------------------------------------------------------------ one writer per output folder (issue 21)
def test_a_second_writer_is_refused_naming_the_holder_and_a_dead_ones_lock_is_taken_over(tmp_path):
    from cosim.outdir import FolderBusy, lock, lock_path

    out = tmp_path / "o"
    code = ("import sys, time; sys.path.insert(0, sys.argv[2]); from cosim.outdir import lock\n"
            "with lock(sys.argv[1]):\n    print('held', flush=True); time.sleep(60)\n")
    p = subprocess.Popen([sys.executable, "-c", code, str(out), str(ROOT)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "held"
        with pytest.raises(FolderBusy, match=f"pid {p.pid} on "):
            with lock(out):
                pass
        from cosim.runner import run_to_dir

        with pytest.raises(ValueError, match="is being written by"):
            run_to_dir(scenario_from_dict(QUICK), out)
        sw = _toml(tmp_path / "sw.toml", 'scenario = "paper-fig7"\n[grid]\n"reference.nominal" = [400]\n')
        from cosim.sweeps import load_sweep

        with pytest.raises(ValueError, match="is being written by"):
            run_sweep(load_sweep(sw), out, workers=1, progress=False)
    finally:
        p.kill()
        p.wait()
    assert lock_path(out.resolve()).exists()     # the dead holder's file is left: taken over
    with lock(out):
        assert str(os.getpid()) in lock_path(out.resolve()).read_text()
    assert not lock_path(out.resolve()).exists()


# ------------------------------------------------------------------ signals at the edges (issue 21)
def test_ctrl_c_during_the_dask_start_up_stops_the_sweep(tmp_path, monkeypatch):
    """The Ctrl-C arrives while the LocalCluster starts (sent from inside its constructor): it is
    delivered when the start-up ends, the cluster is closed, and the sweep stops with its table."""
    import dask.distributed

    real = dask.distributed.LocalCluster

    def cluster_hit_by_ctrl_c(*a, **kw):
        os.kill(os.getpid(), signal.SIGINT)
        return real(*a, **kw)

    monkeypatch.setattr(dask.distributed, "LocalCluster", cluster_hit_by_ctrl_c)
    sw = _toml(tmp_path / "sw.toml", """
        scenario = "paper-fig7"
        [base]
        duration = 1200.0
        [grid]
        "reference.nominal" = [400, 500]
    """)
    from cosim.sweeps import SweepInterrupted, load_sweep

    t0 = time.monotonic()
    with pytest.raises(SweepInterrupted, match="0 of 2"):
        run_sweep(load_sweep(sw), tmp_path / "o", workers=1, progress=False)
    assert time.monotonic() - t0 < 60
    assert (tmp_path / "o" / "sweep.csv").exists()


@pytest.mark.parametrize("delay", [0.0, 0.3, 1.5])
def test_two_sigterms_at_any_moment_give_one_line_and_keep_what_was_done(tmp_path, delay):
    """Two SIGTERMs 0.1 s apart, from start-up (imports) to the middle of the run: no traceback,
    exit 143, one line; once the run has started its partial results are kept."""
    sc = _toml(tmp_path / "long.toml", """
        name = "long"
        duration = 600.0
        [controller]
        kind = "lead"
        [outputs]
        plots = false
    """)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen(_cli("run", str(sc), "--out", str(tmp_path / "o"), "--no-progress"), cwd=tmp_path,
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    p.send_signal(signal.SIGTERM)
    time.sleep(0.1)
    p.send_signal(signal.SIGTERM)
    try:
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert "Traceback" not in err, err
    assert p.returncode in (143, -15), err  # -15: the signal came before Python ran at all
    if p.returncode == 143:
        assert _one_line_error(err).startswith("pneumo")
    if (tmp_path / "o").exists():
        assert json.loads((tmp_path / "o" / "summary.json").read_text())["status"] == "interrupted"
    assert not list(tmp_path.glob(".o.*"))


@pytest.mark.parametrize("key, value, fragment", [
    ("controller.forgetting", 5.0, "must be in (0, 1]"),
    ("controller.poles.wn", -1.0, "must be > 0"),
    ("plant.parameters.p_supply", -5.0, "outside its allowed range"),
    ("plant.parameters.kp", -1.0, "outside its allowed range"),
])
def test_an_events_bad_value_is_refused_before_the_run(key, value, fragment):
    doc = dict(QUICK, duration=2.0, controller={"kind": "adaptive"},
               events=[{"time": 1.0, "set": {key: value}}])
    with pytest.raises(ScenarioError, match=f"events.0.set.{key}") as exc:
        scenario_from_dict(doc)
    assert fragment in str(exc.value)


def test_an_event_the_fmu_refuses_ends_the_run_as_a_fault_with_its_results(crashy2, tmp_path):
    from cosim.runner import run_to_dir

    doc = _crashy_doc(crashy2, 0)
    doc["events"] = [{"time": 0.5, "set": {"plant.parameters.tau": -1.0}}]
    s = run_to_dir(scenario_from_dict(doc), tmp_path / "o")
    assert s["status"] == "fault" and "event at t = 0.5 s refused" in s["message"]
    assert s["fault_time_s"] == pytest.approx(0.5, abs=0.02)
    assert pd.read_csv(tmp_path / "o" / "results.csv")["t_s"].iloc[-1] == pytest.approx(0.5, abs=0.02)


@pytest.mark.parametrize("mode, fragment", [(1, "died with SIGSEGV"), (3, "timeout"), (0, None)])
def test_fmu_simulate_of_a_crashing_or_hanging_fmu_keeps_the_rows_so_far(crashy2, tmp_path, capfd, mode, fragment):
    out = tmp_path / "r.csv"
    rc = main(["fmu", "simulate", str(crashy2), "--set", f"crash_mode={mode}", "--set", "crash_time=0.5",
               "--stop-time", "1", "--step", "0.01", "--out", str(out), "--timeout", "3"])
    err = capfd.readouterr().err
    df = pd.read_csv(out)
    if fragment is None:
        assert rc == 0 and len(df) == 101
        return
    assert rc == 1
    assert fragment in _one_line_error(err)
    assert len(df) == 50 and df["time"].iloc[-1] == pytest.approx(0.49)


# ------------------------------------------------------------------ bounded inputs (issue 21)
@pytest.mark.parametrize("body, fragment", [
    ("", "no data rows"),
    ("1,2\n" * 11, "more than 10 data rows; the limit is 10"),
    ("1,2\n,\n3,nan\n", "row 3 (line 4): column 'y' value 'nan' is not a finite number"),
    ("1,2\n3,\n", "row 2 (line 3): column 'y' value '' is not a finite number"),
    ("1,2\nx,4\n", "row 2 (line 3): column 'u' value 'x'"),
    ("1,2\n1e200,4\n", "row 2 (line 3): column 'u' value '1e200' is larger in magnitude than 1e+100"),
])
def test_identify_reading_is_bounded_and_names_the_bad_row(tmp_path, monkeypatch, body, fragment):
    import cosim.identify_io as io

    monkeypatch.setattr(io, "MAX_ROWS", 10)
    f = tmp_path / "d.csv"
    f.write_text("u, y\n" + body)
    with pytest.raises(ValueError) as exc:
        io.load_columns(f, "u", "y")
    assert fragment in str(exc.value)


def test_identify_reading_skips_blank_rows_and_keeps_the_values(tmp_path):
    from cosim.identify_io import load_columns

    f = tmp_path / "d.csv"
    f.write_text("t,u,y\n0, 1.5,2\n\n1,,\n2,-3e-3, 4\n")
    u, y = load_columns(f, "u", "y")
    assert u.tolist() == [1.5, -3e-3] and y.tolist() == [2.0, 4.0]


@pytest.mark.parametrize("limit, value, fragment", [("MAX_MEMBERS", 1, "has 2 archive members; the limit is 1"),
                                                    ("MAX_EXTRACTED_BYTES", 1000, "would extract to")])
def test_fmu_archives_are_checked_for_size_before_extraction(crashy2, tmp_path, monkeypatch, limit, value, fragment):
    import fmu.archive as archive

    monkeypatch.setattr(archive, limit, value)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    with pytest.raises(archive.CorruptFmuError, match=fragment):
        archive.extract(crashy2)
    assert not list(tmp_path.glob("pneumo_fmu_*"))


# ------------------------------------------------------------------ cross-field checks and strict types (issue 21)
@pytest.mark.parametrize("doc, fragment", [
    ({"duration": 0.005}, "shorter than two controller samples"),
    ({"plant": {"stroke_counts": [100, 50]}}, "with lowest < highest"),
    ({"limits": {"p_min": 5e5, "p_max": 2e5}}, "must be above p_min"),
    ({"duration": 2.0, "outputs": {"identify_order": 2, "identify_start": 3.0}}, "outputs.identify_start"),
    ({"duration": "600"}, "duration: Input should be a valid number"),
    ({"outputs": {"plots": "false"}}, "outputs.plots: Input should be a valid boolean"),
    ({"seed": "3"}, "seed: Input should be a valid integer"),
    ({"controller": {"order": "2"}}, "controller.order"),
])
def test_scenario_values_are_checked_together_and_strictly(doc, fragment):
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(dict(QUICK, **doc))
    assert fragment in str(exc.value)


def test_a_switch_after_the_end_is_warned_about(tmp_path):
    import warnings

    from cosim.scenario import load_scenario

    f = _toml(tmp_path / "s.toml", "duration = 2.0\n[controller]\nswitch_time = 5.0\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_scenario(str(f))
    assert any("never takes over" in str(w.message) for w in caught)


@pytest.mark.parametrize("text, fragment", [
    ('scenario = "paper-fig7"\n[grid]\n', "the [grid] table is empty"),
    ('scenario = "paper-fig7"\n[outputs]\ncase_results = "false"\n[grid]\n"reference.nominal" = [400]\n',
     "outputs.case_results: must be true or false"),
])
def test_sweep_files_are_checked_strictly(tmp_path, capsys, text, fragment):
    f = tmp_path / "sw.toml"
    f.write_text(text)
    assert main(["sweep", str(f), "--out", str(tmp_path / "o")]) == 2
    assert fragment in _one_line_error(capsys.readouterr().err)


def test_a_toml_file_with_a_byte_order_mark_is_read(tmp_path):
    from cosim.scenario import load_scenario

    f = tmp_path / "bom.toml"
    f.write_bytes(b'\xef\xbb\xbfname = "bom"\nduration = 0.5\n[controller]\nkind = "lead"\n')
    assert load_scenario(str(f)).name == "bom"


def test_fmu_simulate_step_longer_than_the_run_is_refused(crashy2, tmp_path, capfd):
    assert main(["fmu", "simulate", str(crashy2), "--stop-time", "1", "--step", "2", "--isolate", "never",
                 "--out", str(tmp_path / "r.csv")]) == 2
    assert "--step 2 s is longer than the run" in _one_line_error(capfd.readouterr().err)


def test_quick_demo_scenarios_drop_the_events_after_their_end():
    from cosim.scenario import load_scenario, shortened

    sc = shortened(load_scenario("payload-change"), 8.0)
    assert sc.duration == 8.0 and not sc.events and not sc.compare_lead


def test_scenarios_into_a_closed_pipe_is_quiet(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run(f"'{sys.executable}' -m pneumo_cli.cli scenarios | head -1", shell=True, cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() and r.stderr == ""


@pytest.mark.parametrize("argv, fragment", [
    (["--dashboard", "nonsense"], "--dashboard 'nonsense': give HOST:PORT"),
    (["--timeout", "-1"], "--timeout -1"),
])
def test_sweep_options_are_one_line_errors(tmp_path, capsys, argv, fragment):
    sw = _toml(tmp_path / "sw.toml", 'scenario = "paper-fig7"\n[base]\nduration = 0.5\n[grid]\n"reference.nominal" = [400]\n')
    assert main(["sweep", str(sw), "--out", str(tmp_path / "o"), "--no-progress", *argv]) == 2
    assert fragment in _one_line_error(capsys.readouterr().err)


def test_ctrl_c_on_a_sweep_with_a_hanging_case_leaves_no_process_or_folder(crashy2, tmp_path):
    import tomli_w

    sc = tmp_path / "s.toml"
    sc.write_bytes(tomli_w.dumps(_crashy_doc(crashy2, 3)).encode())
    sw = _toml(tmp_path / "sw.toml", f"""
        scenario = "{sc}"
        [grid]
        "plant.parameters.crash_time" = [0.2, 0.3]
    """)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, PYTHONPATH=str(ROOT), TMPDIR=str(tmp))
    p = subprocess.Popen(_cli("sweep", str(sw), "--out", str(tmp_path / "o"), "--workers", "1", "--no-progress"),
                         cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_glob(tmp, "pneumo_child_*/rows.f64", 60)
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    try:
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130, err
    assert "Traceback" not in err
    t0 = time.time()
    while time.time() - t0 < 10 and list(tmp.glob("pneumo_*")):
        time.sleep(0.2)
    assert not list(tmp.glob("pneumo_*"))
    r = subprocess.run(["pgrep", "-f", "cosim.isolation"], capture_output=True, text=True)
    mine = [pid for pid in r.stdout.split() if Path(f"/proc/{pid}/environ").exists()
            and str(tmp).encode() in Path(f"/proc/{pid}/environ").read_bytes()]
    assert not mine


def test_a_run_folder_of_a_version_without_markers_is_still_replaced(tmp_path):
    from cosim.runner import run_to_dir

    out = tmp_path / "o"
    run_to_dir(scenario_from_dict(QUICK), out)
    (out / ".pneumo-run").unlink()         # as an earlier version wrote it
    run_to_dir(scenario_from_dict(QUICK), out)
    (out / ".pneumo-run").unlink()
    (out / "mine.txt").write_text("x")     # ... but not once the user put something else there
    with pytest.raises(ValueError, match="was not written by 'pneumo run'"):
        run_to_dir(scenario_from_dict(QUICK), out)


def test_ctrl_c_while_the_command_line_imports_gives_one_line(tmp_path):
    """As ``python -m pneumo_cli.cli`` (``sys.argv[0] == "-m"`` while the package imports): a Ctrl-C
    20 ms into the ~0.3 s import of the package is one line and exit 130, not its traceback."""
    code = ("import sys; sys.argv[0] = '-m'; print('ready', flush=True)\n"
            "import pneumo_cli.cli\n"
            "sys.exit(pneumo_cli.cli.main(['run', 'paper-fig7', '--out', sys.argv[1], '--no-progress']))\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "o")], cwd=tmp_path, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(0.02)
    p.send_signal(signal.SIGINT)
    try:
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130, err
    assert "Traceback" not in err and _one_line_error(err).startswith("pneumo")


def test_an_interrupt_that_surfaces_as_an_import_error_is_one_line(monkeypatch, capsys):
    """numpy's C-extension import turns a KeyboardInterrupt into an ImportError; after a signal such
    an error is the interrupt (exit 130, one line), without a signal it stays an error."""
    import pneumo_cli.cli as cli
    from common import signals

    monkeypatch.setattr(signals, "_received", [])  # this process's record, restored afterwards

    def broken_import(**kw):
        signals._received.append(signal.SIGINT)  # what the handler records as the signal arrives
        raise ImportError("PyCapsule_Import could not import module \"datetime\"")

    monkeypatch.setattr(cli, "build_parser", broken_import)
    assert cli.main(["run", "paper-fig7"]) == 130
    assert capsys.readouterr().err.strip() == "pneumo run: interrupted"

    def plain_broken_import(**kw):
        raise ImportError("no module named x")

    monkeypatch.setattr(cli, "build_parser", plain_broken_import)
    with pytest.raises(ImportError):
        cli.main(["run", "paper-fig7"])
