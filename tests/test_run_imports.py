"""What ``pneumo run paper-fig7`` does not import (issue 24: its start-up is its wall time): the
modules that no part of the run needs, each a few ms of CPU before the figures are handed over."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: each: why the run does without it
NOT_IMPORTED = {
    "numpy.ctypeslib": "the FMU's buffers viewed with np.frombuffer (fmu.bound, cosim.fine_loop)",
    "controller.pem": "the estimators the run does not use (controller.estimators)",
    "controller.bcls": "the same",
    "controller.ivls": "the same",
    "controller.structured": "the same",
    "tqdm": "no progress bar without a terminal",
}

_PROBE = ("import atexit, sys\n"
          "from pneumo_cli import cli\n"
          "watch = sys.argv[1].split(',')\n"
          "atexit.register(lambda: print(' '.join(sorted(m for m in watch if m in sys.modules)) or 'none', flush=True))\n"
          "sys.argv = ['pneumo'] + sys.argv[2:]\n"
          "cli.script()\n")


def test_pneumo_run_does_without_the_modules_it_does_not_need(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PYDANTIC_DISABLE_PLUGINS"}
    env.update(PYTHONPATH=str(ROOT), PNEUMO_CACHE=os.environ.get("PNEUMO_CACHE", str(tmp_path / "c")))
    r = subprocess.run([sys.executable, "-c", _PROBE, ",".join(NOT_IMPORTED), "run", "paper-fig7", "--out",
                        str(tmp_path / "o"), "--plots", "none", "--no-progress"],
                       capture_output=True, text=True, cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[0].startswith("paper-fig7: ok")
    assert r.stdout.splitlines()[-1] == "none", {m: NOT_IMPORTED[m] for m in r.stdout.split()[-1].split()}
