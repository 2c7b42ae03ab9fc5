"""An FMU from a third-party tool (pythonfmu, FMI 2.0 CS) driven through FmuPlant."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from fmu.errors import FmuCallError, FmuUsageError, UnknownVariableError
from fmu.loader import FmuPlant
from pythonfmu_build import build_pythonfmu

RES = Path(__file__).resolve().parent / "resources" / "third_party" / "linear_plant.py"


def _exact(t, u, tau, J, gain=1.0):
    """beta(t) of tau P' = gain u - P, J omega' = P, beta' = omega from rest, u constant."""
    k = gain * u / J
    return k * (t * t / 2 - tau * t + tau * tau * (1 - np.exp(-t / tau)))


@pytest.fixture(scope="module")
def linear_fmu(tmp_path_factory):
    fmu = build_pythonfmu(RES, tmp_path_factory.mktemp("pythonfmu"))
    assert fmu.name == "LinearPlant.fmu"
    return fmu


def test_validates(linear_fmu):
    assert validate_fmu(str(linear_fmu)) == []


def test_step_response_matches_exact_solution(linear_fmu):
    tau, J, u, h = 0.02, 0.3, 2.0, 1.0 / 910
    with FmuPlant.open(linear_fmu, instance_name="lin") as plant:
        info = plant.info
        assert info["fmi_version"] == "2.0" and info["kind"] == "cs"
        assert set(info["parameters"]) == {"tau", "J_hat", "gain"}
        plant.set_parameters({"tau": tau, "J_hat": J})
        plant.setup()
        io = plant.bind(inputs=["u"], outputs=["beta", "omega"])
        n = 910
        Y = np.array([io.step(h, u)[0] for _ in range(n)])
        t = (np.arange(n) + 1) * h
        ref = _exact(t, u, tau, J)
        assert np.max(np.abs(Y - ref)) / np.max(np.abs(ref)) < 1e-12
        assert plant.time == pytest.approx(n * h)
        with pytest.raises(FmuUsageError, match="canGetAndSetFMUstate"):
            plant.get_state()
        with pytest.raises(UnknownVariableError, match="J_hat"):
            plant.set_parameters({"J": 1.0})
        plant.reset()
        assert plant.time == 0.0 and io.read()[0] == 0.0
        y = io.step(h, u)[0]
        assert y == pytest.approx(_exact(h, u, tau, J), rel=1e-12)


def test_nan_output_is_reported(linear_fmu):
    with FmuPlant.open(linear_fmu) as plant:
        with pytest.raises(ValueError, match="'gain' is NaN"):
            plant.set_parameters({"gain": math.nan})
        plant.set_parameters({"gain": 1e308})
        plant.setup()
        io = plant.bind(inputs=["u"], outputs=["beta"])
        with pytest.raises(FmuCallError, match="non-finite values of beta"):
            io.step(0.01, 1e308)
        with pytest.raises(ValueError, match="inputs must be finite"):
            io.step(0.01, math.nan)
