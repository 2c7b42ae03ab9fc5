import math

import pytest

from models.errors import ParameterError
from models.parameters import PAPER_PARAMETERS, ModelOptions, ParameterSet


def test_every_parameter_has_unit_description_and_source():
    for p in PAPER_PARAMETERS:
        assert p.unit and p.description and p.source, p.name
        p.check(p.value)  # defaults lie in their own ranges


def test_toml_round_trip(tmp_path):
    ps = ParameterSet.paper().with_overrides({"p_supply": 7e5}, thermo="isothermal")
    f = tmp_path / "p.toml"
    ps.save(f)
    back = ParameterSet.load(f)
    assert back.values == ps.values
    assert back.options == ps.options


def test_partial_file_overrides_defaults(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[parameters]\nkp = 2e-5\n")
    ps = ParameterSet.load(f)
    assert ps["kp"] == 2e-5 and ps["J"] == ParameterSet.paper()["J"]


@pytest.mark.parametrize(
    "overrides, fragment",
    [
        ({"A_a": 0.0}, "'A_a'"),
        ({"x_dead_b": -1e-3}, "'x_dead_b'"),
        ({"p_supply": 0.9e5}, "'p_supply'"),
        ({"p_supply": 1.005e5}, "'p_supply'"),  # above 1 bar but not above p_atm
        ({"Cf": 1.5}, "'Cf'"),
        ({"bore": 0.03}, "unknown parameter 'bore'"),
        ({"kp": "fast"}, "must be a number"),
    ],
)
def test_unphysical_values_are_refused_with_the_name_and_range(overrides, fragment):
    with pytest.raises(ParameterError) as exc:
        ParameterSet.paper().with_overrides(overrides)
    assert fragment in str(exc.value)


def test_unknown_name_in_file_is_refused(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[parameters]\nkpp = 2e-5\n")
    with pytest.raises(ParameterError, match="did you mean kp"):
        ParameterSet.load(f)


def test_bad_option_is_refused():
    with pytest.raises(ParameterError, match="thermo"):
        ModelOptions(thermo="magic")


def test_sampling_and_encoder_defaults_are_the_papers():
    ps = ParameterSet.paper()
    assert ps["control_rate"] == 91.0
    assert ps["counts_per_rev"] == 4000
    assert math.isclose(ps.rad_per_count, 2 * math.pi / 4000)
