"""common.statmemo: a value of files' contents read back while the files keep their size and
modification time, computed again when one changes; fmu.build's key through it (issue 24)."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from common import statmemo
from common.statmemo import by_stat


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache" / "stat"


def _old(path, seconds=60):
    """``path``'s modification time moved ``seconds`` into the past (out of the racy window)."""
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns - int(seconds * 1e9)))


def _counting(files):
    calls = []

    def compute():
        calls.append(1)
        return "|".join(f.read_text() for f in files)

    return compute, calls


def test_unchanged_files_are_not_read_again_and_an_edit_is(tmp_path, cache):
    a, b = tmp_path / "a.c", tmp_path / "b.c"
    a.write_text("one")
    b.write_text("two")
    _old(a), _old(b)
    compute, calls = _counting([a, b])
    assert by_stat("t", "ctx", [a, b], compute) == "one|two" and len(calls) == 1
    assert by_stat("t", "ctx", [a, b], compute) == "one|two" and len(calls) == 1  # read back
    assert len(list(cache.glob("t-*.json"))) == 1
    b.write_text("three")  # new size and time
    _old(b)
    assert by_stat("t", "ctx", [a, b], compute) == "one|three" and len(calls) == 2
    st = b.stat()
    b.write_text("four!")  # same size as "three": the modification time alone tells
    os.utime(b, ns=(st.st_atime_ns, st.st_mtime_ns + 1))
    assert by_stat("t", "ctx", [a, b], compute) == "one|four!" and len(calls) == 3
    assert by_stat("t", "other ctx", [a, b], compute) == "one|four!" and len(calls) == 4  # the context is in the key


def test_a_file_just_written_is_hashed_every_time(tmp_path, cache):
    a = tmp_path / "a.c"
    a.write_text("fresh")  # within statmemo.RACY_S of now
    compute, calls = _counting([a])
    assert by_stat("t", "", [a], compute) == "fresh"
    assert by_stat("t", "", [a], compute) == "fresh"
    assert len(calls) == 2 and not cache.exists()
    assert statmemo.RACY_S > 0


def test_missing_file_and_unwritable_cache(tmp_path, monkeypatch):
    a = tmp_path / "a.c"
    a.write_text("x")
    _old(a)
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    monkeypatch.setenv("PNEUMO_CACHE", str(blocker))  # the cache cannot be created: only costs the computation
    compute, calls = _counting([a])
    assert by_stat("t", "", [a], compute) == "x" and by_stat("t", "", [a], compute) == "x" and len(calls) == 2

    def fails():
        raise FileNotFoundError("gone.c")

    with pytest.raises(FileNotFoundError):  # a file that is gone: the computation reports it
        by_stat("t", "", [tmp_path / "gone.c"], fails)


def test_fmu_key_is_kept_and_an_edited_source_is_hashed_again_and_rebuilt(tmp_path, cache, monkeypatch):
    from fmu import build
    from models.parameters import ParameterSet

    src = tmp_path / "c"
    shutil.copytree(build.C_DIR, src)
    for f in src.iterdir():
        _old(f)
    monkeypatch.setattr(build, "C_DIR", src)
    p = ParameterSet.paper()
    key = build._hash_inputs(2, "cs", p)
    assert len(list(cache.glob("fmu-key-*.json"))) == 1
    reads = []
    real_read = type(src).read_bytes
    monkeypatch.setattr(type(src), "read_bytes", lambda self: reads.append(self) or real_read(self))
    assert build._hash_inputs(2, "cs", p) == key and not reads  # kept: no source read
    count = build.BUILD_COUNT
    first = build.build_fmu(2, "cs", p, cache_dir=tmp_path / "fmus")
    assert build.BUILD_COUNT == count + 1
    assert build.build_fmu(2, "cs", p, cache_dir=tmp_path / "fmus") == first and build.BUILD_COUNT == count + 1
    model = src / "plant_core.c"
    model.write_text(real_read(model).decode() + "\n/* edited */\n")
    _old(model, 30)
    reads.clear()
    edited = build._hash_inputs(2, "cs", p)
    assert edited != key and reads  # hashed again
    second = build.build_fmu(2, "cs", p, cache_dir=tmp_path / "fmus")
    assert second != first and build.BUILD_COUNT == count + 2 and second.exists()


def test_compiler_identity_is_kept_until_the_compiler_changes(tmp_path, cache, monkeypatch):
    from common import ccache

    runs = tmp_path / "runs"
    cc = tmp_path / "fakecc"
    cc.write_text(f"#!/bin/sh\necho x >> {runs}\necho 'fakecc 1.0'\n")
    cc.chmod(0o755)
    _old(cc)
    monkeypatch.setenv("CC", str(cc))

    def identity():
        ccache._identity.cache_clear()  # a new process
        return ccache.compiler_identity()

    try:
        assert identity() == f"{cc} | fakecc 1.0" and identity() == f"{cc} | fakecc 1.0"
        assert runs.read_text().count("x") == 1
        cc.write_text(f"#!/bin/sh\necho x >> {runs}\necho 'fakecc 2.0 (upgraded)'\n")  # a new compiler
        _old(cc, 30)
        assert identity() == f"{cc} | fakecc 2.0 (upgraded)" and runs.read_text().count("x") == 2
        cc.write_text("#!/bin/sh\nexit 1\n")  # a broken compiler is asked again each time, never kept
        _old(cc, 20)
        assert identity() is None and identity() is None
        monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
        assert identity() is None
    finally:
        ccache._identity.cache_clear()


def test_libc_name_is_find_library_s_and_kept(cache, monkeypatch):
    import ctypes.util

    from fmu import fmpy_import

    if not fmpy_import.LD_CACHE.exists():
        pytest.skip("no linker cache on this system: the lookup is not kept")
    expected = ctypes.util.find_library("c")
    calls = []
    real = ctypes.util.find_library
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: calls.append(name) or real(name))
    assert fmpy_import.libc_name() == expected and calls == ["c"]
    assert fmpy_import.libc_name() == expected and calls == ["c"]  # read back: no ldconfig run
    import fmpy

    assert fmpy.libc._name == expected  # what FMPy's own lookup gives


def _corrupt_member(fmu, member: str):
    """One byte of ``member``'s compressed data flipped in place (same size)."""
    import zipfile

    with zipfile.ZipFile(fmu) as zf:
        info = zf.getinfo(member)
    data = bytearray(fmu.read_bytes())
    # the local header: 30 bytes, then the name and the extra field, then the data
    n, e = int.from_bytes(data[info.header_offset + 26:info.header_offset + 28], "little"), \
        int.from_bytes(data[info.header_offset + 28:info.header_offset + 30], "little")
    at = info.header_offset + 30 + n + e + info.compress_size // 2
    data[at] ^= 0xFF
    fmu.write_bytes(bytes(data))


def test_fmu_crc_pass_is_kept_until_the_archive_changes_and_sources_are_not_extracted(tmp_path, cache,
                                                                                       monkeypatch):
    import zipfile

    from fmu import archive
    from fmu.build import build_fmu
    from fmu.errors import CorruptFmuError

    fmu = tmp_path / "plant.fmu"
    fmu.write_bytes(build_fmu(2, "cs").read_bytes())
    _old(fmu)
    tests = []
    real = zipfile.ZipFile.testzip
    monkeypatch.setattr(zipfile.ZipFile, "testzip", lambda self: tests.append(1) or real(self))
    names = archive.check_archive(fmu)
    assert archive.check_archive(fmu) == names and len(tests) == 1  # the pass is kept
    d = Path(archive.extract(fmu))
    try:
        assert (d / "modelDescription.xml").is_file() and (d / "binaries").is_dir()
        assert any(n.startswith("sources/") for n in names) and not (d / "sources").exists()
    finally:
        archive.remove_extracted(d)
    _corrupt_member(fmu, "sources/plant_core.c")  # a member that is not extracted: still checked
    _old(fmu, 30)
    with pytest.raises(CorruptFmuError, match="corrupt"):
        archive.check_archive(fmu)
    with pytest.raises(CorruptFmuError, match="corrupt"):  # a failure is never kept
        archive.check_archive(fmu)
    assert len(tests) == 3
