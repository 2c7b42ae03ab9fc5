"""The install step (setup.py): a failed compile of the prebuilt kernels and FMUs stops the install.

setuptools' editable install silences errors of a customised ``build_py``; the compile is therefore a
``build`` sub-command of its own (``build_prebuilt``), whose errors both a wheel build and an editable
install pass on. Checked here with a compiler that fails (``CC=false``): quick, and it must neither
succeed nor touch the prebuilt files the source tree already has.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PREBUILT = ROOT / "common" / "_prebuilt"


def _setup(args: list[str], tmp_path: Path, **env) -> subprocess.CompletedProcess:
    e = {k: v for k, v in os.environ.items() if k != "PNEUMO_NO_PREBUILD"}
    e.update(env)
    return subprocess.run([sys.executable, "setup.py", "-q", *args], cwd=ROOT, env=e, capture_output=True,
                          text=True, timeout=600)


def _snapshot() -> dict:
    return {p.relative_to(PREBUILT).as_posix(): p.stat().st_mtime_ns
            for p in PREBUILT.rglob("*") if p.is_file()} if PREBUILT.is_dir() else {}


@pytest.mark.parametrize("command", [
    ["build", "--build-base"],            # what a wheel (pip install .) runs
    ["editable_wheel", "--dist-dir"],     # what pip install -e . runs
])
def test_a_failing_compiler_stops_the_install(command, tmp_path):
    before = _snapshot()
    res = _setup([*command, str(tmp_path / "out")], tmp_path, CC="false")
    assert res.returncode != 0, res.stdout[-2000:] + res.stderr[-2000:]
    assert "compiling the kernels and built-in FMUs failed" in res.stderr
    assert "'false' is not usable" in res.stderr        # the compiler is named, and how to fix it
    assert "set CC to a C compiler" in res.stderr
    assert _snapshot() == before                         # the working prebuilt files are kept
    assert not (ROOT / "common" / "_prebuilt.new").exists()


def test_no_prebuild_installs_without_a_compiler(tmp_path):
    res = _setup(["build", "--build-base", str(tmp_path / "out")], tmp_path, CC="false", PNEUMO_NO_PREBUILD="1")
    assert res.returncode == 0, res.stderr[-2000:]
    assert "PNEUMO_NO_PREBUILD is set" in res.stderr
    assert (tmp_path / "out").is_dir()
