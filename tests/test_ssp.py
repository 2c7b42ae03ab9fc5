"""``pneumo export-ssp`` and ``pneumo run system.ssp`` (issue 25): the SSD reads with FMPy, the SSP
runs with the master to the scenario's numbers, and a plant FMU that stands in for the built-in one
gives in the master what the two FMUs give in a loop of FMPy only."""
from __future__ import annotations

import zipfile

import numpy as np
import pandas as pd
import pytest
from fmpy.ssp.ssd import read_ssd

from cosim.master import Master
from cosim.scenario import load_scenario, shortened
from cosim.ssp import CONNECTIONS, export_ssp, scenario_from_ssp

from fmpy_coupling import couple

LEAD = """
name = "lead-ssp"
duration = 2.0
[plant]
kind = "builtin"
[reference]
nominal = 560
[[reference.components]]
kind = "sine"
amplitude = 60.0
frequency = 1.0
[controller]
kind = "lead"
[[events]]
time = 1.0
set = { "plant.parameters.J" = 0.3 }
"""


def _lead(tmp_path):
    f = tmp_path / "sc.toml"
    f.write_text(LEAD)
    return load_scenario(str(f))


def _counts(sc):
    res = Master(sc).setup().run()
    assert res.status == "ok", res.message
    return res.recorder.column("beta_counts"), res.recorder.column("u_dac_V")


def _replace(ssp, member, data: bytes, out):
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(out, "w") as zout:
        for info in zin.infolist():
            zout.writestr(info, data if info.filename == member else zin.read(info.filename))
    return out


def test_the_ssd_reads_with_fmpy(tmp_path):
    ssp = export_ssp(_lead(tmp_path), tmp_path / "system.ssp")
    ssd = read_ssd(str(ssp))   # validates against the SSP 1.0 schema
    assert sorted(c.name for c in ssd.system.elements) == ["ctrl", "plant"]
    got = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    assert got == set(CONNECTIONS)
    (binding,) = ssd.system.parameterBindings
    names = {p.name: float(p.value) for ps in binding.parameterValues for p in ps.parameters}
    assert "plant.beta_start" in names and names["plant.beta_start"] == pytest.approx(560 * 2 * np.pi / 4000, rel=1e-2)
    assert names["ctrl.reference_nominal"] == 560.0 and "ctrl.kp" in names and "ctrl.lead_K" in names


@pytest.mark.parametrize("which,v", [("lead", 2), ("paper-fig7", 3),
                                     pytest.param("payload-change", 2, marks=pytest.mark.slow)])
def test_the_ssp_runs_to_the_numbers_of_its_scenario(tmp_path, which, v):
    """payload-change (whole): its plant event comes back from the SSP's scenario.toml."""
    if which == "lead":
        sc = _lead(tmp_path)
    else:
        sc = load_scenario(which)
        sc = shortened(sc, 7.0) if which == "paper-fig7" else sc
    sc.plant.fmi_version = v
    ssp = export_ssp(sc, tmp_path / "system.ssp")
    back = scenario_from_ssp(ssp, tmp_path / "work")
    assert back.plant.kind == "fmu"
    from fmpy import read_model_description

    for name in ("plant", "ctrl"):
        md = read_model_description(str(tmp_path / "work" / "resources" / f"{name}.fmu"))
        assert md.fmiVersion.startswith(str(v)), name
    want, got = _counts(sc), _counts(back)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_pneumo_run_system_ssp(tmp_path):
    from pneumo_cli.cli import main

    f = tmp_path / "sc.toml"
    f.write_text(LEAD)
    ssp = tmp_path / "system.ssp"
    assert main(["export-ssp", str(f), "--out", str(ssp)]) == 0
    assert main(["run", str(ssp), "--out", str(tmp_path / "a"), "--no-progress"]) == 0
    assert main(["run", str(f), "--out", str(tmp_path / "b"), "--no-progress"]) == 0
    a = pd.read_csv(tmp_path / "a" / "results.csv", comment="#")
    b = pd.read_csv(tmp_path / "b" / "results.csv", comment="#")
    np.testing.assert_array_equal(a["beta_counts"], b["beta_counts"])
    np.testing.assert_array_equal(a["u_dac_V"], b["u_dac_V"])


def test_a_plant_fmu_standing_in_runs_as_two_fmus_in_fmpy(tmp_path):
    """The SSP's plant replaced by another plant FMU (here the built-in model with a heavier arm as
    its own default): the master's run of the SSP is the FMPy loop of the two FMUs."""
    from fmu.build import build_fmu
    from models.parameters import ParameterSet

    sc = _lead(tmp_path)
    sc.events = []
    ssp = export_ssp(sc, tmp_path / "system.ssp")
    other = build_fmu(2, "cs", ParameterSet.paper().with_overrides({"J": 0.3}), out=tmp_path / "other.fmu")
    ssp2 = _replace(ssp, "resources/plant.fmu", other.read_bytes(), tmp_path / "other.ssp")
    back = scenario_from_ssp(ssp2, tmp_path / "work")
    counts, _ = _counts(back)
    assert not np.array_equal(counts, _counts(sc)[0])   # the stand-in is another plant
    with zipfile.ZipFile(ssp2) as zf:
        zf.extract("resources/ctrl.fmu", tmp_path / "x")
    ssd = read_ssd(str(ssp2))
    start = {p.name[len("plant."):]: float(p.value) for ps in ssd.system.parameterBindings[0].parameterValues
             for p in ps.parameters if p.name.startswith("plant.")}
    out = couple(other, tmp_path / "x" / "resources" / "ctrl.fmu", sc.duration, 91.0, 100, start)
    np.testing.assert_array_equal(out["counts"], counts)


def test_an_ssp_whose_ctrl_fmu_is_not_its_scenarios_is_refused(tmp_path):
    from cosim.controller_fmu import build_controller

    sc = _lead(tmp_path)
    ssp = export_ssp(sc, tmp_path / "system.ssp")
    other = sc.model_copy(deep=True)
    other.analog.v_sat = 9.0
    ctrl = build_controller(other, 2)
    bad = _replace(ssp, "resources/ctrl.fmu", ctrl.read_bytes(), tmp_path / "bad.ssp")
    with pytest.raises(ValueError, match="not the controller FMU of its scenario"):
        scenario_from_ssp(bad, tmp_path / "work")


def test_an_ssp_of_other_components_or_connections_is_refused(tmp_path):
    ssp = export_ssp(_lead(tmp_path), tmp_path / "system.ssp")
    with zipfile.ZipFile(ssp) as zf:
        ssd = zf.read("SystemStructure.ssd").decode()
    swapped = ssd.replace('startElement="plant" startConnector="dp"', 'startElement="plant" startConnector="beta"', 1) \
                 .replace('endElement="ctrl" endConnector="dp"', 'endElement="ctrl" endConnector="dp"', 1)
    bad = _replace(ssp, "SystemStructure.ssd", swapped.encode(), tmp_path / "bad.ssp")
    with pytest.raises(ValueError, match="connections must be exactly"):
        scenario_from_ssp(bad, tmp_path / "w1")
    renamed = ssd.replace('name="ctrl"', 'name="controller"').replace('Element="ctrl"', 'Element="controller"')
    bad = _replace(ssp, "SystemStructure.ssd", renamed.encode(), tmp_path / "bad2.ssp")
    with pytest.raises(ValueError, match="'plant' and 'ctrl'"):
        scenario_from_ssp(bad, tmp_path / "w2")
