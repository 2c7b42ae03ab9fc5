"""docs/reference.md is generated from the scenario and sweep models and cannot drift from them."""
import pytest

from studies import reference_doc
from cosim.scenario import Scenario


def test_committed_reference_equals_the_generated_one():
    assert reference_doc.DOC_PATH.read_text() == reference_doc.generate(), \
        "docs/reference.md is out of date: run python -m studies.reference_doc"


def test_every_scenario_key_is_listed_with_its_default_and_unit():
    text = reference_doc.generate()
    assert "| `nominal` | number | `600` | counts |" in text
    assert "| `switch_time` | number | `5` | s |" in text
    assert "| `case_results` | boolean | `false` |" in text            # sweep file
    assert "| `u_ctrl_V` | V |" in text                                 # results.csv
    for table in ("[plant.mapping]", "[controller.lead]", '[[reference.components]] kind = "ramp"', "[[events]]",
                  "[random]", "[plant.inputs]"):
        assert f"### `{table}`" in text


def test_a_field_without_description_stops_the_generator(monkeypatch):
    field = Scenario.model_fields["duration"]
    monkeypatch.setattr(field, "description", None)
    with pytest.raises(ValueError, match="duration: no description"):
        reference_doc.generate()


def test_check_mode(tmp_path, capsys):
    out = tmp_path / "ref.md"
    assert reference_doc.main(["--check", "--out", str(out)]) == 1
    assert reference_doc.main(["--out", str(out)]) == 0
    assert reference_doc.main(["--check", "--out", str(out)]) == 0
