"""fmu.describe: model-description inspection, mapping suggestion and the text table."""
from __future__ import annotations

import json
import tomllib

import pytest

from fmu.describe import describe, format_text, mapping_toml, suggest_mapping


def _vars(d):
    return {v["name"]: v for v in d["variables"]}


def test_builtin_me3(fmu_me3):
    d = describe(fmu_me3)
    assert d["fmi_version"] == "3.0" and d["fmi_major"] == 3
    assert set(d["interfaces"]) == {"me"}
    me = d["interfaces"]["me"]
    assert me["modelIdentifier"] == "pneumo_plant_me3"
    # FMI 3.0's plural spelling, which FMPy 0.3 does not parse, is read from the raw XML
    assert me["providesDirectionalDerivative"] is True
    assert me["canGetAndSetFMUstate"] is True
    assert d["number_of_continuous_states"] == 6
    assert d["state_names"] == ["beta", "omega", "p_a", "p_b", "T_a", "T_b"]
    assert d["number_of_event_indicators"] == 0
    assert d["default_experiment"]["stop_time"] == 2.0
    assert d["default_experiment"]["step_size"] == pytest.approx(1 / 9100)
    v = _vars(d)
    assert v["u_valve"]["causality"] == "input" and v["u_valve"]["unit"] == "V"
    assert isinstance(v["u_valve"]["start"], float)
    assert v["p_supply"]["start"] == 6e5 and v["p_supply"]["variability"] == "tunable"
    assert v["der(p_a)"]["derivative_of"] == "p_a"
    assert v["beta"]["state"] is True and v["beta"]["unit"] == "rad"
    assert v["p_a"]["nominal"] == 1e5
    json.dumps(d)  # JSON-ready


def test_builtin_cs2_and_cs3(fmu_cs2, fmu_cs3):
    d2, d3 = describe(fmu_cs2), describe(fmu_cs3)
    assert d2["fmi_version"] == "2.0" and d3["fmi_version"] == "3.0"
    for d in (d2, d3):
        assert set(d["interfaces"]) == {"cs"}
        cs = d["interfaces"]["cs"]
        assert cs["canHandleVariableCommunicationStepSize"] is True
        assert cs["canGetAndSetFMUstate"] is True
        assert cs["needsExecutionTool"] is False
        assert "providesDirectionalDerivative" in cs
        assert d["number_of_continuous_states"] == 0
    assert _vars(d2)["u_valve"]["type"] == "Real" and _vars(d3)["u_valve"]["type"] == "Float64"


def test_suggested_mapping_of_builtin(fmu_cs2):
    d = describe(fmu_cs2)
    m = suggest_mapping(d)
    assert {k: m[k] for k in ("input", "input_kind", "beta", "beta_unit", "dp", "p_a", "p_b")} == {
        "input": "u_valve", "input_kind": "valve", "beta": "beta", "beta_unit": "rad", "dp": "dp",
        "p_a": "p_a", "p_b": "p_b"}
    snippet = mapping_toml(d)
    doc = tomllib.loads(snippet)
    from cosim.scenario import PlantSpec

    spec = PlantSpec.model_validate(doc["plant"])  # ready to paste: validates as a scenario's [plant]
    assert spec.kind == "fmu" and spec.mapping.dp == "dp" and spec.fmu_kind == "cs"


def test_format_text(fmu_me3):
    text = format_text(describe(fmu_me3))
    assert "FMI version    3.0" in text and "Model Exchange" in text
    assert "providesDirectionalDerivative" in text
    assert "u_valve" in text and "p_supply" in text
    assert "[plant.mapping]" in text


XML3 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="lin" instantiationToken="{x}">
  <ModelExchange modelIdentifier="lin_me" providesDirectionalDerivatives="true" needsCompletedIntegratorStep="false"/>
  <CoSimulation modelIdentifier="lin_cs" canHandleVariableCommunicationStepSize="true" fixedInternalStepSize="0.001"/>
  <DefaultExperiment stopTime="3"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <UInt64 name="n" valueReference="1" causality="structuralParameter" variability="fixed" start="2"/>
    <Float64 name="A" valueReference="2" causality="parameter" variability="tunable" start="0 1 -4 -0.8">
      <Dimension valueReference="1"/><Dimension valueReference="1"/>
    </Float64>
    <Float64 name="x" valueReference="3" causality="local" variability="continuous" start="0 0">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="der(x)" valueReference="4" causality="local" variability="continuous" derivative="3">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="u" valueReference="5" causality="input" variability="continuous" start="0" unit="V" min="-10" max="10"/>
    <Float64 name="y" valueReference="6" causality="output" variability="continuous">
      <Dimension start="3"/>
    </Float64>
    <Float64 name="theta" valueReference="7" causality="output" variability="continuous" unit="rad"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="6"/>
    <Output valueReference="7"/>
    <ContinuousStateDerivative valueReference="4"/>
    <EventIndicator valueReference="7"/>
  </ModelStructure>
</fmiModelDescription>
"""


def test_fmi3_arrays_and_capabilities_from_xml(tmp_path):
    d_dir = tmp_path / "lin"
    d_dir.mkdir()
    (d_dir / "modelDescription.xml").write_text(XML3)
    d = describe(d_dir)
    v = _vars(d)
    assert v["A"]["shape"] == ["n", "n"] and v["A"]["size"] == 4
    assert v["A"]["start"] == [0.0, 1.0, -4.0, -0.8]
    assert v["y"]["shape"] == [3] and v["y"]["size"] == 3
    assert v["n"]["causality"] == "structuralParameter" and v["n"]["start"] == 2
    assert v["u"]["min"] == -10 and v["u"]["max"] == 10
    assert d["interfaces"]["me"]["providesDirectionalDerivative"] is True
    assert d["interfaces"]["cs"]["fixedInternalStepSize"] == 0.001
    assert d["number_of_continuous_states"] == 2 and d["state_names"] == ["x"]
    assert d["number_of_event_indicators"] == 1
    assert d["default_experiment"]["stop_time"] == 3 and d["default_experiment"]["step_size"] is None
    m = suggest_mapping(d)
    assert m["input"] == "u" and m["beta"] == "theta" and m["dp"] is None and m["input_kind"] == "command"
    assert 'dp = ""' in mapping_toml(d)
    assert "n" in format_text(d) and "nxn" in format_text(d)


def test_errors(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        describe(tmp_path / "missing.fmu")
    bad = tmp_path / "bad.fmu"
    bad.write_text("not a zip")
    with pytest.raises(ValueError, match="not a ZIP"):
        describe(bad)


def test_c_test_fmus(request):
    for name, version, events in (("ball2", "2.0", True), ("ball3", "3.0", True),
                                  ("arm3_2", "2.0", False), ("arm3_3", "3.0", False)):
        d = describe(request.getfixturevalue(name))
        assert d["fmi_version"] == version
        assert (d["number_of_event_indicators"] > 0) == events
    d = describe(request.getfixturevalue("arm3_3_me"))
    assert set(d["interfaces"]) == {"me"}
    assert sorted(d["state_names"]) == ["P", "beta", "omega"]
    v = _vars(d)
    assert v["tau"]["start"] == 0.015 and v["J_hat"]["start"] == 0.15
    assert suggest_mapping(d)["input"] == "u" and suggest_mapping(d)["beta"] == "beta"
    d = describe(request.getfixturevalue("linear3"))
    v = _vars(d)
    assert v["n"]["causality"] == "structuralParameter"
    assert "n" in v["A"]["shape"]
