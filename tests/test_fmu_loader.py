"""The uniform plant interface (fmu.loader.FmuPlant) over the three FMU kinds."""
from __future__ import annotations

import os

import numpy as np
import pytest

from fmu.errors import FmuUsageError, UnknownVariableError
from fmu.loader import FmuPlant
from models.parameters import PLANT_PARAMETERS
from fmu_fixtures import H, model, params, trim

KINDS = ["cs2", "cs3", "me3"]


@pytest.mark.parametrize("kind", KINDS)
def test_info(all_fmus, kind):
    with FmuPlant.open(all_fmus[kind]) as plant:
        info = plant.info
        assert info["fmi_version"] == ("2.0" if kind == "cs2" else "3.0")
        assert info["kind"] == ("me" if kind == "me3" else "cs")
        assert info["inputs"]["u_valve"]["unit"] == "V"
        assert set(model().output_names) <= set(info["outputs"])
        for p in PLANT_PARAMETERS:  # the controller settings are not FMU variables (issue 10)
            e = info["parameters"][p.name]
            assert e["unit"] == p.unit and e["start"] == params()[p.name] and e["description"]
        assert info["parameters"]["p_a_start"]["start"] == pytest.approx(trim(600).x_si["p_a"])


@pytest.mark.parametrize("kind", KINDS)
def test_state_save_restore_is_identical(all_fmus, kind):
    u0 = trim(600).u
    with FmuPlant.open(all_fmus[kind]) as plant:
        plant.setup()
        io = plant.bind(["u_valve"], ["beta", "omega", "p_a", "dp"])
        for _ in range(50):
            io.step(H, u0 + 0.5)
        s = plant.get_state()
        t_saved = plant.time
        a = np.array([io.step(H, u0 + 0.5 * np.sin(k)).copy() for k in range(100)])
        plant.set_state(s)
        assert plant.time == t_saved
        b = np.array([io.step(H, u0 + 0.5 * np.sin(k)).copy() for k in range(100)])
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("kind", KINDS)
def test_reset_and_parameters(all_fmus, kind):
    u0 = trim(600).u
    with FmuPlant.open(all_fmus[kind]) as plant:
        plant.set_parameters({"p_supply": 7e5})
        plant.setup(start_time=1.0)
        assert plant.time == 1.0
        assert plant.get("p_supply") == 7e5
        io = plant.bind(["u_valve"], ["beta", "p_a"])
        y0 = io.read().copy()
        a = np.array([io.step(H, u0 + 1.0).copy() for _ in range(200)])
        plant.reset()
        assert plant.time == 1.0 and plant.get("p_supply") == 7e5
        np.testing.assert_allclose(io.read(), y0, rtol=0, atol=0)
        b = np.array([io.step(H, u0 + 1.0).copy() for _ in range(200)])
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=0)
        assert plant.time == pytest.approx(1.0 + 200 * H)


def test_start_values_and_tunable_parameters(fmu_cs2):
    tr = trim(200)
    with FmuPlant.open(fmu_cs2) as plant:
        plant.setup(start_values={f"{s}_start": tr.x_si[s] for s in model().state_names}, )
        v = plant.get(["beta", "p_a", "p_b"])
        np.testing.assert_allclose(v, [tr.x_si["beta"], tr.x_si["p_a"], tr.x_si["p_b"]], rtol=1e-14)
        io = plant.bind(["u_valve"], ["beta"])
        for _ in range(100):
            io.step(H, tr.u)
        assert abs(io.read()[0] - tr.x_si["beta"]) < 1e-6  # trim holds
        plant.set_parameters({"m_arm": 3.0})                    # tunable: changes the dynamics
        for _ in range(500):
            io.step(H, tr.u)
        assert abs(io.read()[0] - tr.x_si["beta"]) > 1e-5
        plant.set({"u_valve": 0.2})
        assert plant.get("u_valve") == 0.2
        with pytest.raises(FmuUsageError, match="fixed"):
            plant.set_parameters({"p_a_start": 3e5})


def test_unknown_names(fmu_cs2):
    with FmuPlant.open(fmu_cs2) as plant:
        with pytest.raises(UnknownVariableError, match=r"p_suply.*did you mean p_supply.*available: .*R_gas"):
            plant.set_parameters({"p_suply": 7e5})
        with pytest.raises(UnknownVariableError):
            plant.setup(start_values={"nope": 1})
        plant.setup()
        with pytest.raises(UnknownVariableError, match="available"):
            plant.bind(["u_valve"], ["not_an_output"])
        with pytest.raises(UnknownVariableError):
            plant.bind(["beta"], [])  # an output is not an input
        with pytest.raises(UnknownVariableError):
            plant.get("nothing")


def test_usage_order_and_cleanup(fmu_cs3):
    plant = FmuPlant.open(fmu_cs3, instance_name="p1")
    d = plant._dir
    assert os.path.isdir(d)
    with pytest.raises(FmuUsageError, match="setup"):
        plant.bind(["u_valve"], ["beta"])
    with pytest.raises(FmuUsageError, match="setup"):
        plant.get_state()
    plant.setup()
    with pytest.raises(FmuUsageError):
        plant.setup()
    plant.step(H)
    assert plant.time == pytest.approx(H)
    plant.close()
    assert not os.path.exists(d)
    plant.close()  # idempotent
    with pytest.raises(FmuUsageError, match="closed"):
        plant.get("beta")


def test_two_instances_are_independent(fmu_cs2):
    u0 = trim(600).u
    with FmuPlant.open(fmu_cs2, "a") as a, FmuPlant.open(fmu_cs2, "b") as b:
        a.setup()
        b.setup()
        ia, ib = a.bind(["u_valve"], ["beta"]), b.bind(["u_valve"], ["beta"])
        for _ in range(300):
            ya = ia.step(H, u0 + 1.0)[0]
            yb = ib.step(H, u0 - 1.0)[0]
        assert ya > trim(600).x_si["beta"] > yb
