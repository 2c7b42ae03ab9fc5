"""Bad input: each case gives a clear ValueError/OSError subclass; the CLI exits with code 2."""
from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from pneumo_cli.cli import main
from fmu.errors import (CorruptFmuError, FmuCallError, MissingModelDescriptionError, NoBinaryError,
                        NotAnFmuError, UnknownVariableError, UnsafeArchiveError)
from fmu.loader import FmuPlant
from fmu_fixtures import H

ROOT = Path(__file__).resolve().parent.parent


def _rezip(src: Path, dst: Path, drop=(), add=()):
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w") as zo:
        for info in zi.infolist():
            if not any(info.filename.startswith(d) for d in drop):
                zo.writestr(info, zi.read(info))
        for name, data in add:
            zo.writestr(name, data)
    return dst


def test_missing_file(tmp_path):
    with pytest.raises(NotAnFmuError, match="does not exist"):
        FmuPlant.open(tmp_path / "nope.fmu")


def test_not_a_zip(tmp_path):
    p = tmp_path / "plant.fmu"
    p.write_text("hello")
    with pytest.raises(NotAnFmuError, match="not a ZIP archive"):
        FmuPlant.open(p)
    assert issubclass(NotAnFmuError, ValueError)


def test_corrupt_archive(fmu_cs2, tmp_path):
    data = bytearray(fmu_cs2.read_bytes())
    # damage the compressed data of the first member, keep the central directory intact
    for i in range(200, 400):
        data[i] ^= 0xFF
    p = tmp_path / "corrupt.fmu"
    p.write_bytes(bytes(data))
    with pytest.raises(CorruptFmuError, match="corrupt"):
        FmuPlant.open(p)


def test_missing_model_description(fmu_cs2, tmp_path):
    p = _rezip(fmu_cs2, tmp_path / "nomd.fmu", drop=["modelDescription.xml"])
    with pytest.raises(MissingModelDescriptionError, match="modelDescription.xml"):
        FmuPlant.open(p)


def test_invalid_model_description(fmu_cs2, tmp_path):
    p = _rezip(fmu_cs2, tmp_path / "badmd.fmu", drop=["modelDescription.xml"],
               add=[("modelDescription.xml", "<fmiModelDescription fmiVersion='2.0'><oops")])
    with pytest.raises(CorruptFmuError, match="invalid modelDescription.xml"):
        FmuPlant.open(p)


def test_no_binary_for_platform(fmu_cs3, tmp_path):
    p = _rezip(fmu_cs3, tmp_path / "nobin.fmu", drop=["binaries/"],
               add=[("binaries/aarch64-darwin/pneumo_plant_cs3.dylib", b"\0")])
    with pytest.raises(NoBinaryError, match=r"no binary for this platform.*aarch64-darwin"):
        FmuPlant.open(p)
    assert issubclass(NoBinaryError, OSError)


@pytest.mark.parametrize("entry", ["../evil.txt", "/abs/evil.txt", "resources/../../evil.txt"])
def test_path_traversal_refused_before_extracting(fmu_cs2, tmp_path, entry):
    p = _rezip(fmu_cs2, tmp_path / "evil.fmu", add=[(entry, b"x")])
    with pytest.raises(UnsafeArchiveError, match="unsafe entry"):
        FmuPlant.open(p)
    assert not (tmp_path.parent / "evil.txt").exists()


def test_unknown_parameter_lists_available(fmu_cs2):
    with FmuPlant.open(fmu_cs2) as plant:
        with pytest.raises(UnknownVariableError) as exc:
            plant.set_parameters({"supply_pressure": 7e5})
        msg = str(exc.value)
        assert "supply_pressure" in msg and "p_supply" in msg and "T_a_start" in msg


def test_error_status_becomes_fmu_call_error(fmu_cs2):
    with FmuPlant.open(fmu_cs2) as plant:
        plant.setup()
        with pytest.raises(FmuCallError, match="fmi2SetReal"):
            plant.set({"solver_rtol": -1.0})


@pytest.mark.parametrize("kind", ["cs2", "cs3"])
def test_nan_in_the_model_becomes_fmu_call_error(fmu_cs2, fmu_cs3, kind):
    path = fmu_cs2 if kind == "cs2" else fmu_cs3
    with FmuPlant.open(path) as plant:
        plant.setup()
        io = plant.bind(["u_valve"], ["beta"])
        io.step(H, 0.0)
        # in range, but the flows overflow: inf - inf -> NaN in f at every step size
        plant.set_parameters({"valve_area_max": 1e300})
        with pytest.raises(FmuCallError) as exc:
            io.step(H, 1.0)
        assert exc.value.function.endswith("DoStep") and exc.value.time == pytest.approx(H)
        assert "t = " in str(exc.value)
        # reported as what it is, not as the step-size underflow the retries end in
        assert "model evaluation failed" in str(exc.value) and "underflow" not in str(exc.value)
        # and the FMU stays in an error state that says what failed
        with pytest.raises(FmuCallError, match="error state after.*model evaluation failed"):
            io.step(H, 1.0)


@pytest.mark.parametrize("kind", ["cs2", "cs3", "me3"])
@pytest.mark.parametrize("name, value, fragment", [
    ("R_gas", -287.0, "R_gas = -287 .*outside its declared range"),
    ("kappa", 0.0, "kappa = 0 .*outside its declared range"),
    ("p_supply", -1.0, "p_supply = -1 .*outside its declared range"),
    ("T_supply", 0.0, "T_supply = 0 .*outside its declared range"),
])
def test_out_of_range_parameters_are_refused(all_fmus, kind, name, value, fragment):
    with FmuPlant.open(all_fmus[kind]) as plant:
        plant.setup()
        io = plant.bind(["u_valve"], ["beta"])
        with pytest.raises(FmuCallError, match=fragment):
            plant.set_parameters({name: value})
            io.step(H, 0.0)


def test_cli_bad_params_file_exit_code_2(tmp_path, capsys):
    rc = main(["build-fmu", "--fmi", "2", "--kind", "cs", "--params", str(tmp_path / "missing.toml"),
               "--out", str(tmp_path / "p.fmu")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "missing.toml" in err and "Traceback" not in err


def test_cli_bad_parameter_value_exit_code_2(tmp_path, capsys):
    f = tmp_path / "p.toml"
    f.write_text("[parameters]\np_supply = -3\n")
    assert main(["build-fmu", "--params", str(f), "--out", str(tmp_path / "p.fmu")]) == 2
    assert "p_supply" in capsys.readouterr().err


def test_cli_fmi2_me_exit_code_2(tmp_path, capsys):
    assert main(["build-fmu", "--fmi", "2", "--kind", "me", "--out", str(tmp_path / "p.fmu")]) == 2
    assert "Model Exchange" in capsys.readouterr().err


def test_cli_subprocess_no_traceback(tmp_path):
    exe = Path(sys.executable).parent / "pneumo"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "pneumo_cli.cli"]
    res = subprocess.run(cmd + ["build-fmu", "--out", str(tmp_path / "plant.zip")], capture_output=True,
                         text=True, cwd=ROOT)
    assert res.returncode == 2
    assert "must end in .fmu" in res.stderr and "Traceback" not in res.stderr


def test_cli_builds(tmp_path, monkeypatch, fmu_cache):
    monkeypatch.setenv("PNEUMO_CACHE", str(fmu_cache))
    out = tmp_path / "plant3.fmu"
    assert main(["build-fmu", "--fmi", "3", "--kind", "cs", "--out", str(out)]) == 0
    with FmuPlant.open(out) as plant:
        assert plant.info["fmi_version"] == "3.0"
