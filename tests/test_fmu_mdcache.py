"""fmu.mdcache: a model description read again from the cache equals FMPy's parse of it; another
XML is another entry; a damaged entry is a miss; a description that fails to read is never kept."""
from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmu import archive, mdcache
from fmu.errors import CorruptFmuError
from fmu_fixtures import fmu_cache, fmu_cs2  # noqa: F401 - fixtures


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path / "cache"))
    real = archive._parse_description
    calls: list[str] = []

    def spy(path, validate):
        calls.append(Path(path).name)
        return real(path, validate)

    monkeypatch.setattr(archive, "_parse_description", spy)
    return tmp_path / "cache" / "fmu-descriptions", calls


def _tree(x, seen=None):
    """``x`` (an FMPy description) as nested tuples of plain values, shared objects by first path."""
    seen = {} if seen is None else seen
    if isinstance(x, (str, int, float, bool, type(None))):
        return (type(x).__name__, x)
    if isinstance(x, np.ndarray):
        return ("ndarray", x.dtype.str, x.shape, x.tobytes())
    if id(x) in seen:
        return ("ref", seen[id(x)])
    seen[id(x)] = len(seen)
    if isinstance(x, (list, tuple)):
        return (type(x).__name__, tuple(_tree(v, seen) for v in x))
    if isinstance(x, dict):
        return ("dict", tuple((k, _tree(v, seen)) for k, v in x.items()))
    names = list(getattr(x, "__dict__", {})) + [s for c in type(x).__mro__ for s in getattr(c, "__slots__", ())]
    return (type(x).__name__, tuple((n, _tree(getattr(x, n, None), seen)) for n in names if n != "__weakref__"))


def _with_xml(src: Path, dst: Path, edit) -> Path:
    """A copy of the FMU ``src`` whose modelDescription.xml is ``edit(text)``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(info, data)
    return dst


@pytest.mark.parametrize("validate", [False, True])
def test_a_kept_description_equals_the_parse(cache, fmu_cs2, validate):  # noqa: F811
    folder, calls = cache
    first = archive.read_description(Path(fmu_cs2), validate)
    assert calls == [Path(fmu_cs2).name] and len(list(folder.iterdir())) == 1
    again = archive.read_description(Path(fmu_cs2), validate)
    assert calls == [Path(fmu_cs2).name]   # read back, not parsed
    assert again is not first
    assert _tree(again) == _tree(first)
    assert [v.name for v in again.modelVariables][:3] == [v.name for v in first.modelVariables][:3]
    # and the other flag is its own entry (validation runs the first time it is asked for)
    archive.read_description(Path(fmu_cs2), not validate)
    assert len(calls) == 2 and len(list(folder.iterdir())) == 2


def test_another_xml_is_another_entry(cache, fmu_cs2, tmp_path):  # noqa: F811
    folder, calls = cache
    md = archive.read_description(Path(fmu_cs2), False)
    other = _with_xml(Path(fmu_cs2), tmp_path / "other.fmu",
                      lambda t: t.replace('description="', 'description="changed: ', 1))
    md2 = archive.read_description(other, False)
    assert calls == [Path(fmu_cs2).name, "other.fmu"]
    assert md2.description == "changed: " + md.description
    assert len(list(folder.iterdir())) == 2
    # the same XML in another file (a copy) is the same entry
    same = _with_xml(Path(fmu_cs2), tmp_path / "copy.fmu", lambda t: t)
    assert _tree(archive.read_description(same, False)) == _tree(md)
    assert len(calls) == 2


def test_a_damaged_entry_is_a_miss(cache, fmu_cs2):  # noqa: F811
    folder, calls = cache
    md = archive.read_description(Path(fmu_cs2), False)
    (entry,) = folder.iterdir()
    entry.write_bytes(b"not a pickle")
    again = archive.read_description(Path(fmu_cs2), False)
    assert len(calls) == 2 and _tree(again) == _tree(md)


def test_a_failed_read_is_not_kept(cache, tmp_path):
    folder, calls = cache
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("modelDescription.xml", '<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0"/>')
    for _ in range(2):
        with pytest.raises(CorruptFmuError, match="invalid modelDescription.xml"):
            archive.read_description(bad, True)
    assert len(calls) == 2
    assert not folder.exists() or not any(folder.iterdir())


def test_an_unreadable_archive_goes_to_the_reader(cache, tmp_path):
    _, calls = cache
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"no zip")
    assert mdcache._xml_digest(junk, False) is None
    with pytest.raises(CorruptFmuError):
        archive.read_description(junk, False)
    assert calls == ["junk.fmu"]
