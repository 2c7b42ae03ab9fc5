"""Time tables (cosim/timetable.py): interpolation and the errors a user meets."""
import numpy as np
import pytest

from cosim.timetable import TimeTable, TimeTableError


def _csv(tmp_path, text, name="t.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_linear_and_hold(tmp_path):
    p = _csv(tmp_path, "time,a,b\n0,0,10\n1,2,20\n3,2,0\n")
    lin = TimeTable.from_csv(p)
    assert lin.names == ["a", "b"]
    np.testing.assert_allclose(lin(0.5), [1.0, 15.0])
    np.testing.assert_allclose(lin(2.0), [2.0, 10.0])
    np.testing.assert_allclose(lin(-1.0), [0.0, 10.0])   # end values held outside the table
    np.testing.assert_allclose(lin(9.0), [2.0, 0.0])
    hold = TimeTable.from_csv(p, "hold")
    np.testing.assert_allclose(hold(np.array([0.0, 0.999, 1.0, 2.5])), [[0, 10], [0, 10], [2, 20], [2, 20]])


def test_columns_selects_and_orders(tmp_path):
    p = _csv(tmp_path, "a,time,b\n1,0,2\n3,1,4\n")
    tab = TimeTable.from_csv(p, columns=["b"])
    np.testing.assert_allclose(tab(0.5), [3.0])
    with pytest.raises(TimeTableError, match="no column 'c'"):
        TimeTable.from_csv(p, columns=["c"])


@pytest.mark.parametrize("text, match", [
    ("a,b\n1,2\n", "no 'time' column"),
    ("time,a\n0,1\n1,x\n", "row 3 holds a value that is not a number"),
    ("time,a\n0,1\n2,1\n1,1\n", "must not decrease"),
    ("time,a\n0,1,2\n", "row 2 has 3 fields"),
    ("", "is empty"),
    ("time,a\n", "no rows"),
    ("time,a\n0,nan\n", "non-finite"),
])
def test_bad_tables(tmp_path, text, match):
    with pytest.raises(TimeTableError, match=match):
        TimeTable.from_csv(_csv(tmp_path, text))


def test_missing_file_and_bad_interpolation(tmp_path):
    with pytest.raises(TimeTableError, match="cannot be read"):
        TimeTable.from_csv(tmp_path / "nope.csv")
    with pytest.raises(TimeTableError, match="use 'linear' or 'hold'"):
        TimeTable.from_csv(_csv(tmp_path, "time,a\n0,1\n"), "cubic")
