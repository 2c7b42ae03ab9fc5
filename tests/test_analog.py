import pytest

from controller import PressureCommand, PressureLoop


def test_pressure_loop_eq8_and_saturation():
    pl = PressureLoop(kp=1e-4, v_sat=10.0)
    assert pl.voltage(2e4, 1e4) == pytest.approx(1.0)
    assert pl.voltage(-1e4, 0) == pytest.approx(-1.0)
    assert pl.voltage(1e7, 0) == 10.0 and pl.voltage(-1e7, 0) == -10.0


def test_pressure_command_and_errors():
    assert PressureCommand(1e4)(2.5) == 2.5e4
    with pytest.raises(ValueError, match="kp"):
        PressureLoop(kp=0)
    with pytest.raises(ValueError, match="v_sat"):
        PressureLoop(kp=1, v_sat=-1)
    with pytest.raises(ValueError, match="gain_pa_per_v"):
        PressureCommand(0)
