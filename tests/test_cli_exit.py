"""pneumo_cli.cli.exit_now: the command's quick exit keeps the exit code, the buffered output and the
atexit handlers (only the interpreter's module tear-down is skipped), and waits for other threads."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(code: str):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))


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
