"""The kernels and the default built-in FMUs compiled at install (common/ccache.py, pneumo_cli/prebuild.py,
setup.py): a run needs no C compiler, a build of other options says in one line that it needs one."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from common import ccache
from pneumo_cli import prebuild

ROOT = Path(__file__).resolve().parent.parent
HAVE_GCC = shutil.which("gcc") is not None
NO_CC = "/bin/false"  # a "compiler" that runs and fails


@pytest.fixture
def fresh_identity():
    """The compiler identity is cached per process: forget it around a test."""
    ccache._identity.cache_clear()
    yield
    ccache._identity.cache_clear()


def _env(tmp_path, **extra):
    cache = tmp_path / "empty_cache"
    cache.mkdir(exist_ok=True)
    env = dict(os.environ, CC=NO_CC, PNEUMO_CACHE=str(cache), **extra)
    return env, cache


def _installed_prebuilt():
    """Skip unless common/_prebuilt was made by the install from the present sources."""
    m = ccache.prebuilt_manifest()
    if m is None:
        pytest.skip(f"no prebuilt kernels and FMUs in {ccache.PREBUILT_DIR}: the package was not installed "
                    "with `pip install .` / `pip install -e .` (or with PNEUMO_NO_PREBUILD=1)")
    if not prebuild.is_current():
        pytest.skip(f"{ccache.PREBUILT_DIR} was built from other sources than these (edited since the "
                    "install): run `python -m pneumo_cli.prebuild` (make test does it)")


def test_source_key_ignores_paths_and_compiler(tmp_path, monkeypatch):
    """The prebuilt copy is found by a key of contents only: the same sources in another folder
    (pip's build copy and the installed package) and another $CC give the same key."""
    from fmu.build import _hash_inputs
    from models.parameters import ParameterSet

    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        d.mkdir()
        (d / "k.c").write_text("double twice(double x) { return 2 * x; }\n")
        (d / "k.h").write_text("double twice(double x);\n")
    assert ccache.source_key([a / "k.c"], ["-O2"], [a]) == ccache.source_key([b / "k.c"], ["-O2"], [b])
    assert ccache.source_key([a / "k.c"], ["-O2"], [a]) != ccache.source_key([a / "k.c"], ["-O1"], [a])
    (b / "k.h").write_text("double twice(double);\n")
    assert ccache.source_key([a / "k.c"], ["-O2"], [a]) != ccache.source_key([b / "k.c"], ["-O2"], [b])
    p = ParameterSet.paper()
    key = _hash_inputs(2, "cs", p)
    monkeypatch.setenv("CC", NO_CC)
    assert _hash_inputs(2, "cs", p) == key  # and no compiler needed to compute it


def test_library_suffix_is_fmpys():
    import fmpy

    from fmu.settings import SHARED_LIB_EXT

    assert ccache.shared_library_suffix() == fmpy.sharedLibraryExtension == SHARED_LIB_EXT


@pytest.mark.skipif(not HAVE_GCC, reason="needs gcc to build the prebuilt copy")
def test_prebuilt_library_used_without_compiler(tmp_path, monkeypatch, fresh_identity):
    """A library built by prebuild_into is what build_library returns when the compiler cannot
    run; without it the error is one line naming $CC and the fix."""
    src = tmp_path / "twice.c"
    src.write_text("double twice(double x) { return 2 * x; }\n")
    pre = tmp_path / "prebuilt"
    monkeypatch.setattr(ccache, "PREBUILT_DIR", pre)
    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", "gcc")
    with ccache.prebuild_into(pre):
        built = ccache.build_library("twice", [src], what="the test library")
    assert built.parent == pre / "kernel" and built.suffix == ccache.shared_library_suffix()
    assert json.loads((pre / "manifest.json").read_text())["compiler"].startswith("gcc | ")
    ccache._identity.cache_clear()
    monkeypatch.setenv("CC", NO_CC)
    assert ccache.build_library("twice", [src], what="the test library") == built
    # the cache holds at most the compiler's identity (common.statmemo), no compiled library
    assert not (tmp_path / "cache" / "kernel").exists(), "nothing compiled into the user's cache"
    src.write_text("double twice(double x) { return x + x; }\n")  # other sources: not prebuilt
    with pytest.raises(ccache.CBuildError) as err:
        ccache.build_library("twice", [src], what="the test library")
    msg = str(err.value)
    assert "\n" not in msg and f"'{NO_CC}'" in msg and "the test library" in msg and "set CC" in msg


def test_paper_fig7_runs_without_compiler_and_cache(tmp_path):
    """After the install, paper-fig7 runs with CC=/bin/false and an empty cache, on the compiled
    kernels and FMUs (not the Python fallbacks: checked in a child with the same environment)."""
    _installed_prebuilt()
    env, cache = _env(tmp_path)
    check = ("from controller import kernels, pem_kernel; from cosim import fine_loop, period_loop; from fmu import me\n"
             "from fmu.build import build_fmu; from common import ccache\n"
             "kernels.load()  # the controller core: raises without a fitting library\n"
             "pem_kernel.load()\n"
             "fine_loop.load_library()\n"
             "period_loop.load_library()\n"
             "me.load_library()\n"
             "for v, k in ((2, 'cs'), (3, 'cs'), (3, 'me')):\n"
             "    assert ccache.PREBUILT_DIR in build_fmu(v, k).parents, (v, k)\n")
    res = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, cwd=ROOT, env=env,
                         timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "pneumo_cli.cli", "run", "paper-fig7", "--out", str(out),
                          "--no-progress"], capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary, "summary.json is empty"
    # the value caches (models/: trims and linearisations, fmu-descriptions/: parsed XML, stat/: values
    # kept by their files' size and mtime, common.statmemo) may fill; nothing compiled may land there
    value_caches = {"models", "fmu-descriptions", "stat"}
    compiled = [f for f in cache.rglob("*") if f.is_file() and f.relative_to(cache).parts[0] not in value_caches]
    assert not compiled, f"nothing may be compiled into the cache: {compiled}"


def test_build_fmu_needs_compiler_only_for_other_options(tmp_path):
    """`pneumo build-fmu` of the default plant copies the prebuilt FMU without a compiler; with
    other parameters it stops with one line saying the compiler is missing (exit 2)."""
    _installed_prebuilt()
    env, _ = _env(tmp_path)
    cli = [sys.executable, "-m", "pneumo_cli.cli", "build-fmu", "--fmi", "2", "--kind", "cs"]
    res = subprocess.run([*cli, "--out", str(tmp_path / "default.fmu")], capture_output=True, text=True,
                         cwd=ROOT, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "default.fmu").stat().st_size > 0
    params = tmp_path / "p.toml"
    params.write_text("[parameters]\np_supply = 7e5\n")
    res = subprocess.run([*cli, "--params", str(params), "--out", str(tmp_path / "other.fmu")], capture_output=True,
                         text=True, cwd=ROOT, env=env, timeout=300)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and f"'{NO_CC}'" in lines[0] and "install gcc or set CC" in lines[0], res.stderr
    assert not (tmp_path / "other.fmu").exists()
