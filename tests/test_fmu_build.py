"""Building the FMUs: validation, metadata, FMPy simulation, rebuild from sources, the cache."""
from __future__ import annotations

import os
import subprocess
import xml.etree.ElementTree as ET
import zipfile

import fmpy
import fmpy.util
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from fmu import build
from fmu.build import build_fmu, fmi_headers_dir
from fmu.settings import NUMERIC_CFLAGS
from models.parameters import PAPER_PARAMETERS, PLANT_PARAMETERS, ParameterSet
from fmu_fixtures import model, params, trim

KINDS = ["cs2", "cs3", "me3"]


@pytest.mark.parametrize("kind", KINDS)
def test_validates(all_fmus, kind):
    assert validate_fmu(str(all_fmus[kind])) == []


@pytest.mark.parametrize("kind", KINDS)
def test_simulate_fmu_with_fmpy(all_fmus, kind):
    res = fmpy.simulate_fmu(str(all_fmus[kind]), stop_time=0.05, output_interval=1e-3,
                            output=["beta", "p_a", "dp", "x_piston"])
    assert len(res) > 10
    for name in ("beta", "p_a", "dp", "x_piston"):
        assert np.all(np.isfinite(res[name]))
    # started at the trim: the arm stays put
    assert abs(res["beta"][-1] - trim(600).x_si["beta"]) < 1e-6


def test_me_simulates_with_fmpy_euler(fmu_me3):
    """CasADi's fmi3GetEventIndicators returned fatal with zero indicators; Euler calls it."""
    res = fmpy.simulate_fmu(str(fmu_me3), stop_time=0.01, solver="Euler", step_size=1e-5,
                            output_interval=1e-3, output=["beta", "p_a"])
    assert np.all(np.isfinite(res["p_a"]))


def _md(path):
    with zipfile.ZipFile(path) as zf:
        return ET.fromstring(zf.read("modelDescription.xml")), zf.namelist()


@pytest.mark.parametrize("kind", KINDS)
def test_model_description_contents(all_fmus, kind):
    root, names = _md(all_fmus[kind])
    fmi3 = root.get("fmiVersion").startswith("3")
    units = {u.get("name") for u in root.iter("Unit")}
    if fmi3:
        vars_ = {v.get("name"): (v, v) for v in root.find("ModelVariables")}
    else:
        vars_ = {v.get("name"): (v, v.find("Real")) for v in root.find("ModelVariables")}
    u, ut = vars_["u_valve"]
    assert u.get("causality") == "input" and ut.get("unit") == "V"
    for name, unit in zip(model().output_names, model().output_units):
        v, t = vars_[name]
        assert v.get("causality") == "output" and t.get("unit") == unit
    P = params()
    for p in PLANT_PARAMETERS:
        v, t = vars_[p.name]
        want = "fixed" if p.name in ("beta_mid_counts", "counts_per_rev") else "tunable"
        assert v.get("causality") == "parameter" and v.get("variability") == want, p.name
        assert t.get("unit") == p.unit and v.get("description")
        assert float(t.get("start")) == pytest.approx(P[p.name], rel=1e-15, abs=0)
        lo, hi = p.fmi_bounds()
        assert (t.get("min") and float(t.get("min"))) == (lo if lo is not None else None), p.name
        assert (t.get("max") and float(t.get("max"))) == (hi if hi is not None else None), p.name
    # controller settings are the master's, not the plant's
    for p in PAPER_PARAMETERS:
        if p.role == "controller":
            assert p.name not in vars_, p.name
    # a tool's integrator gets a tolerance; every unit has its SI base units
    assert float(root.find("DefaultExperiment").get("tolerance")) == build.EXPERIMENT_TOLERANCE
    for u in root.iter("Unit"):
        assert u.find("BaseUnit") is not None or u.get("name") == "1", u.get("name")
    tr = trim(P["beta_mid_counts"])
    for s in model().states:
        v, t = vars_[f"{s.name}_start"]
        assert v.get("causality") == "parameter" and t.get("unit") == s.unit
        assert float(t.get("start")) == pytest.approx(tr.x_si[s.name], rel=1e-12, abs=1e-12)
    used = {t.get("unit") for _, t in vars_.values() if t.get("unit")}
    assert used <= units, f"undeclared units {used - units}"
    assert "__assign__der(" not in ET.tostring(root).decode()
    plat = "x86_64-linux" if fmi3 else "linux64"
    assert any(n.startswith(f"binaries/{plat}/") and n.endswith(".so") for n in names)
    assert any(n.startswith("sources/") and n.endswith(".c") for n in names)
    if fmi3:
        assert "sources/buildDescription.xml" in names
    iface = root.find("CoSimulation") if kind != "me3" else root.find("ModelExchange")
    assert iface.get("canGetAndSetFMUstate" if not fmi3 else "canGetAndSetFMUState") == "true"


def _sources(path, tmp_path, fmi3):
    with zipfile.ZipFile(path) as zf:
        zf.extractall(tmp_path / "pkg")
        if fmi3:
            bd = ET.fromstring(zf.read("sources/buildDescription.xml"))
            files = [f.get("name") for f in bd.iter("SourceFile")]
        else:
            md = ET.fromstring(zf.read("modelDescription.xml"))
            files = [f.get("name") for f in md.find("CoSimulation").iter("File")]
    return [f for f in files if f.endswith(".c")]


@pytest.mark.parametrize("kind", KINDS)
def test_rebuild_from_sources(all_fmus, kind, tmp_path):
    fmi3 = kind != "cs2"
    files = _sources(all_fmus[kind], tmp_path, fmi3)
    assert files
    src = tmp_path / "pkg" / "sources"
    out = tmp_path / "rebuilt.so"
    # the flags that change the numbers as the FMU records them (buildDescription.xml for FMI 3)
    numeric = NUMERIC_CFLAGS
    if fmi3:
        sfs = ET.parse(src / "buildDescription.xml").getroot().find("BuildConfiguration/SourceFileSet")
        numeric = sfs.get("compilerOptions").split()
        assert numeric == NUMERIC_CFLAGS
    cmd = ["gcc", "-std=c99", *numeric, "-fPIC", "-shared", f"-I{src}", f"-I{fmi_headers_dir()}",
           *[str(src / f) for f in files], "-o", str(out), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True)
    # every source the description lists is in the archive, next to the headers it includes
    root, names = _md(all_fmus[kind])
    assert {f"sources/{f}" for f in files} <= set(names)
    assert "modelDescription.xml" in names
    # the rebuilt binary, in place of the shipped one, loads and runs like it
    iface = root.find("ModelExchange" if kind == "me3" else "CoSimulation")
    plat = "x86_64-linux" if fmi3 else "linux64"
    shipped = tmp_path / "pkg" / "binaries" / plat / f"{iface.get('modelIdentifier')}.so"
    assert f"binaries/{plat}/{shipped.name}" in names
    shipped.write_bytes(out.read_bytes())
    rebuilt = tmp_path / "rebuilt.fmu"
    fmpy.util.create_zip_archive(rebuilt, tmp_path / "pkg")
    opts = dict(stop_time=0.02, output_interval=1e-3, output=["beta", "p_a"], start_values={"u_valve": 0.5})
    ref = fmpy.simulate_fmu(str(all_fmus[kind]), **opts)
    res = fmpy.simulate_fmu(str(rebuilt), **opts)
    assert len(res) == len(ref) > 10
    assert abs(res["beta"][-1] - ref["beta"][0]) > 1e-6, "the input must move the arm"
    for name in ("beta", "p_a"):
        np.testing.assert_allclose(res[name], ref[name], rtol=1e-9, atol=0)


def test_cache_hit_does_not_recompile(tmp_path):
    count = build.BUILD_COUNT
    p1 = build_fmu(2, "cs", cache_dir=tmp_path)
    assert build.BUILD_COUNT == count + 1
    mtime = p1.stat().st_mtime_ns
    p2 = build_fmu(2, "cs", cache_dir=tmp_path)
    assert p2 == p1 and build.BUILD_COUNT == count + 1 and p1.stat().st_mtime_ns == mtime
    # an explicit output is copied from the cache, atomically, without compiling
    out = build_fmu(2, "cs", cache_dir=tmp_path, out=tmp_path / "out" / "plant.fmu")
    assert out.read_bytes() == p1.read_bytes() and build.BUILD_COUNT == count + 1
    umask = os.umask(0)
    os.umask(umask)
    assert (out.stat().st_mode & 0o777) == 0o666 & ~umask, "the .fmu must be written with the umask"
    assert not [f for f in (tmp_path / "out").iterdir() if f.name.endswith(".tmp")]
    # other parameters: another entry
    p3 = build_fmu(2, "cs", ParameterSet.paper().with_overrides({"p_supply": 7e5}), cache_dir=tmp_path)
    assert p3 != p1 and build.BUILD_COUNT == count + 2
    root, _ = _md(p3)
    ps = [v for v in root.find("ModelVariables") if v.get("name") == "p_supply"][0]
    assert float(ps.find("Real").get("start")) == 7e5


def test_cache_dir_from_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path / "c"))
    assert build.default_cache_dir() == tmp_path / "c" / "fmu"


@pytest.mark.parametrize("args", [(4, "cs"), (2, "xx"), (2, "me")])
def test_bad_build_arguments(args, tmp_path):
    with pytest.raises(ValueError):
        build_fmu(*args, cache_dir=tmp_path)


def test_bad_output_suffix(tmp_path):
    with pytest.raises(ValueError, match=r"\.fmu"):
        build_fmu(2, "cs", cache_dir=tmp_path, out=tmp_path / "x.zip")
