"""pneumo_cli.cli.exit_now: the command's quick exit keeps the exit code, the buffered output and the
atexit handlers (only the interpreter's module tear-down is skipped), and waits for other threads;
every exit path of the console entry (0, 2, 1, 130, 143) keeps its code, its output and its files;
``pneumo run``'s progress bar is drawn on a terminal only."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _buffered(env: dict) -> dict:
    """``env`` without PYTHONUNBUFFERED: stdout to a pipe is then block-buffered, as a user's is, so
    that output lost by an exit without a flush would show."""
    env.pop("PYTHONUNBUFFERED", None)
    return env


def _run(code: str):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                          env=_buffered(dict(os.environ, PYTHONPATH=str(ROOT))))


def test_exit_now_keeps_the_code_the_buffered_output_and_the_exit_handlers():
    r = _run("import atexit, sys\n"
             "from pneumo_cli.cli import exit_now\n"
             "atexit.register(lambda: print('handler ran'))\n"
             "sys.stdout.write('unflushed ')\n"
             "sys.stderr.write('err')\n"
             "exit_now(3)\n"
             "print('not reached')\n")
    assert r.returncode == 3
    assert r.stdout == "unflushed handler ran\n"
    assert r.stderr == "err"


def test_exit_now_waits_for_a_running_thread():
    r = _run("import threading, time\n"
             "from pneumo_cli.cli import exit_now\n"
             "def late():\n"
             "    time.sleep(0.2)\n"
             "    print('thread done', flush=True)\n"
             "threading.Thread(target=late).start()\n"
             "exit_now(0)\n")
    assert r.returncode == 0 and r.stdout == "thread done\n"


def test_python_m_pneumo_cli_exits_with_the_command_s_code(tmp_path):
    for module in ("pneumo_cli", "pneumo_cli.cli"):
        r = subprocess.run([sys.executable, "-m", module, "run", "no-such-scenario", "--out", str(tmp_path / "o")],
                           capture_output=True, text=True, cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)))
        assert r.returncode == 2 and "no-such-scenario" in r.stderr, (module, r.stderr)


# -------------------------------------------------- every exit path of the console entry (issue 24)
LONG = """
name = "long"
duration = DURATION
[controller]
kind = "lead"
[outputs]
plots = false
"""


def _scenario(tmp_path, duration: float):
    p = tmp_path / "s.toml"
    p.write_text(LONG.replace("DURATION", repr(duration)))
    return p


def _command(*args):
    return [sys.executable, "-m", "pneumo_cli.cli", *map(str, args)]


def _env(tmp_path):
    return _buffered(dict(os.environ, PYTHONPATH=str(ROOT),
                          PNEUMO_CACHE=os.environ.get("PNEUMO_CACHE", str(tmp_path / "c"))))


def _complete_csv(path: Path) -> int:
    text = path.read_text()
    lines = text.splitlines()
    assert text.endswith("\n") and lines[0].startswith("t_s,")
    width = len(lines[0].split(","))
    assert all(len(ln.split(",")) == width for ln in lines[1:])
    return len(lines) - 1


def test_ok_run_exits_0_with_all_its_output_and_files(tmp_path):
    out = tmp_path / "o"
    r = subprocess.run(_command("run", _scenario(tmp_path, 1.0), "--out", out), capture_output=True, text=True,
                       cwd=tmp_path, env=_env(tmp_path))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 2 and lines[0].startswith("long: ok;") and lines[1] == f"results in {out.resolve()}"
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"
    assert _complete_csv(out / "results.csv") > 80  # 1 s at ~91 Hz


def test_usage_error_exits_2_with_its_line(tmp_path):
    r = subprocess.run(_command("run", "--out"), capture_output=True, text=True, cwd=tmp_path, env=_env(tmp_path))
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith("pneumo run: error:") and r.stderr.endswith("(see 'pneumo run --help')\n")


def test_bug_exits_1_with_its_line_and_log(tmp_path):
    code = ("import sys\n"
            "import pneumo_cli.commands.scenarios as cmd\n"
            "def boom(args):\n"
            "    print('before the bug')\n"
            "    raise RuntimeError('a bug')\n"
            "_register = cmd.register\n"
            "def register(sub):\n"
            "    _register(sub)\n"
            "    sub.choices['scenarios'].set_defaults(func=boom)\n"
            "cmd.register = register\n"
            "sys.argv = ['pneumo', 'scenarios']\n"
            "from pneumo_cli.cli import script\n"
            "script()\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                       env=dict(_env(tmp_path), PNEUMO_CACHE=str(tmp_path / "c")))
    assert r.returncode == 1 and r.stdout == "before the bug\n"
    assert "pneumo scenarios: internal error: RuntimeError: a bug" in r.stderr
    log = Path(r.stderr.split("traceback in ")[1].split(";")[0])
    assert "Traceback" in log.read_text()


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupt_exits_130_or_143_with_the_partial_results(tmp_path, sig, code):
    out = tmp_path / "o"
    p = subprocess.Popen(_command("run", _scenario(tmp_path, 20000.0), "--out", out), cwd=tmp_path,
                         env=_env(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.monotonic()  # running once its hidden work folder holds the FMU log
        while (time.monotonic() - t0 < 120 and p.poll() is None
               and not list(tmp_path.glob(".o.partial-*/fmu.log"))):
            time.sleep(0.05)
        time.sleep(1.5)  # past the set-up: the simulation is recording
        p.send_signal(sig)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == code, stderr
    assert stdout == "" and stderr == f"pneumo run: interrupted; partial results in {out}\n"
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    assert _complete_csv(out / "results.csv") > 0


# ------------------------------------------------------------- the progress bar on a terminal only
_PROBE = ("import sys\n"
          "from pneumo_cli import cli\n"
          "code = cli.main(sys.argv[1:])\n"
          "print('tqdm imported' if 'tqdm' in sys.modules else 'no tqdm', flush=True)\n"
          "sys.exit(code)\n")


def test_run_without_a_terminal_has_no_bar_and_no_tqdm(tmp_path):
    r = subprocess.run([sys.executable, "-c", _PROBE, "run", _scenario(tmp_path, 4.0), "--out", tmp_path / "o"],
                       capture_output=True, text=True, cwd=tmp_path, env=_env(tmp_path))
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == "no tqdm" and r.stderr == ""


@pytest.mark.parametrize("flags, bar", [([], True), (["--no-progress"], False)])
def test_run_on_a_terminal_shows_the_bar_unless_told_not_to(tmp_path, flags, bar):
    pty = pytest.importorskip("pty")
    import fcntl
    import struct
    import termios

    master, slave = pty.openpty()
    # a terminal of 80 columns: on one of 0 (a new pty's size) tqdm draws an empty bar
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    try:
        p = subprocess.Popen([sys.executable, "-c", _PROBE, "run", _scenario(tmp_path, 4.0), "--out", tmp_path / "o",
                              *flags], stdout=subprocess.PIPE, stderr=slave, text=True, cwd=tmp_path,
                             env=_env(tmp_path))
        os.close(slave)
        err = b""
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # EIO: the child closed the terminal
                break
            if not chunk:
                break
            err += chunk
        stdout, _ = p.communicate(timeout=60)
    finally:
        os.close(master)
    assert p.returncode == 0, err
    assert stdout.splitlines()[-1] == ("tqdm imported" if bar else "no tqdm")
    assert (b"long:" in err and b"%|" in err) == bar, err


def test_help_and_sys_exit_keep_their_code_and_output(tmp_path):
    r = subprocess.run(_command("--help"), capture_output=True, text=True, cwd=tmp_path, env=_env(tmp_path))
    assert r.returncode == 0 and r.stdout.startswith("usage: pneumo") and "report" in r.stdout and r.stderr == ""
    code = ("import sys\n"
            "from pneumo_cli import cli\n"
            "def main():\n"
            "    print('out')\n"
            "    sys.exit(ARG)\n"
            "cli.main = main\n"
            "cli.script()\n")
    for arg, rc, err in (("'a message'", 1, "a message\n"), ("None", 0, ""), ("7", 7, "")):
        r = subprocess.run([sys.executable, "-c", code.replace("ARG", arg)], capture_output=True, text=True,
                           cwd=tmp_path, env=_env(tmp_path))
        assert (r.returncode, r.stdout, r.stderr) == (rc, "out\n", err), arg
