"""Names, FMI 3 arrays, structural parameters and types in the loader (fmu/variables.py)."""
import numpy as np
import pytest

from fmu.errors import FmuCallError, FmuUsageError, UnknownVariableError
from fmu.loader import FmuPlant
from fmu.variables import parse_name


def test_parse_name():
    assert parse_name("y") == ("y", None)
    assert parse_name("y[2]") == ("y", (2,))
    assert parse_name("A[1, 2]") == ("A", (1, 2))
    assert parse_name("der(x)") == ("der(x)", None)


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_structural_parameter_resizes_arrays(linear3, kind):
    A = [-1.0, 0, 0, 0, -2.0, 0, 0, 0, -3.0]
    with FmuPlant.open(linear3, kind=kind) as p:
        p.setup(start_values={"n": 3, "A": A, "B": [1, 1, 1], "C": [1, 1, 1], "x0": [1, 2, 3]})
        assert p.get("A") == A
        assert p.get("x[2]") == 2.0
        io = p.bind(["u"], ["x[1]", "x[3]", "y"])
        for _ in range(100):
            y = io.step(0.01, 0.0)
        t = 1.0
        np.testing.assert_allclose(y, [np.exp(-t), 3 * np.exp(-3 * t), np.exp(-t) + 2 * np.exp(-2 * t)
                                       + 3 * np.exp(-3 * t)], rtol=1e-6)


def test_float32_parameter_and_output(linear3_me):
    with FmuPlant.open(linear3_me) as p:
        p.setup(start_values={"k32": 2.0, "D": 1.0, "C": [0.0, 0.0]})
        assert p.get("k32") == 2.0
        io = p.bind(["u"], ["y", "y32"])
        y = io.step(1e-3, 0.25)
        assert y[0] == 0.5 and y[1] == np.float32(0.5)   # y = D k32 u


@pytest.mark.parametrize("values, err, match", [
    ({"mode": 1}, FmuUsageError, r"'mode' is an integer variable \(Int32\); only Float64 and Float32"),
    ({"flag": 1}, FmuUsageError, r"'flag' is a Boolean variable"),
    ({"A": [1, 2]}, FmuUsageError, r"'A' has 4 element\(s\) \(shape 2x2"),
    ({"D": [1, 2]}, FmuUsageError, r"'D' is a scalar; got 2 value\(s\)"),
    ({"n": -1}, FmuUsageError, "cannot be negative"),
    ({"n": 9}, FmuCallError, r"FMU log: .*n must be in 1..8 but was 9"),   # the FMU's own check
    ({"AA": 1}, UnknownVariableError, "did you mean A"),
])
def test_bad_values_are_refused_with_the_reason(linear3_me, values, err, match):
    with FmuPlant.open(linear3_me) as p:
        with pytest.raises(err, match=match):
            p.setup(start_values=values)


def test_structural_parameter_after_setup_is_refused(linear3_me):
    with FmuPlant.open(linear3_me) as p:
        p.setup()
        with pytest.raises(FmuUsageError, match="only be set before setup"):
            p.set({"n": 3})
        with pytest.raises(UnknownVariableError, match="no input 'x'"):
            p.bind(["x"], [])
