"""Scenario files are typed strictly, field by field: a string is not a number, a number is not a
boolean, a float is not an integer; an integer is a number (``nominal = 600``)."""
import pytest

from cosim.scenario import ScenarioError, scenario_from_dict


@pytest.mark.parametrize("doc, key", [
    ({"reference": {"nominal": "600"}}, "reference.nominal"),
    ({"duration": "20"}, "duration"),
    ({"controller": {"order": 2.0}}, "controller.order"),
    ({"controller": {"order": "2"}}, "controller.order"),
    ({"controller": {"forgetting": True}}, "controller.forgetting"),
    ({"outputs": {"plots": 1}}, "outputs.plots"),
    ({"outputs": {"plots": "false"}}, "outputs.plots"),
    ({"compare_lead": "yes"}, "compare_lead"),
    ({"seed": 1.5}, "seed"),
    ({"plant": {"parameters": {"J": "0.3"}}}, "plant.parameters.J"),
    ({"reference": {"components": [{"kind": "sine", "amplitude": "70", "frequency": 1.0}]}},
     "reference.components.0.amplitude"),
    ({"events": [{"time": 1.0, "set": {"controller.forgetting": "0.99"}}]}, "events.0.set"),
])
def test_wrong_types_are_refused_with_the_key(doc, key):
    with pytest.raises(ScenarioError, match=rf"{key}[.a-z]*: "):
        scenario_from_dict(doc)


def test_a_quoted_event_value_gets_one_plain_message():
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict({"events": [{"time": 1.0, "set": {"controller.forgetting": "0.99"}}]})
    assert str(exc.value).endswith("events.0.set: controller.forgetting = '0.99': give a number or true/false, "
                                   "without quotes")


def test_integers_are_numbers_and_lists_are_pairs():
    sc = scenario_from_dict({"reference": {"nominal": 600}, "duration": 5, "plant": {"stroke_counts": [10, 1190]},
                             "events": [{"time": 1, "set": {"reference.nominal": 500,
                                                            "controller.estimation": False}}]})
    assert sc.reference.nominal == 600.0 and isinstance(sc.reference.nominal, float)
    assert sc.plant.stroke_counts == (10.0, 1190.0)
    assert sc.events[0].set == {"reference.nominal": 500, "controller.estimation": False}
