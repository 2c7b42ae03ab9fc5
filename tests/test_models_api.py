"""The notebook-facing linearisation API: models.linearize -> JSON content and python-control."""
import json

import numpy as np
import pytest

import models
from models.study import operating_point_report

control = pytest.importorskip("control")


def test_linearize_as_dict_is_the_cli_json():
    lin = models.linearize(600)
    assert json.dumps(lin.as_dict()) == json.dumps(operating_point_report(600, models.ParameterSet.paper()))


def test_to_control_matches_the_matrices_and_the_arma_model():
    lin = models.linearize(300)
    sys_c = lin.to_control()
    np.testing.assert_array_equal(sys_c.A, lin.A)
    assert sys_c.input_labels == ["u_valve_V"] and sys_c.output_labels == ["beta_rad", "dp_Pa"]
    assert sys_c.state_labels[:4] == ["beta_rad", "omega_rad_per_s", "p_a_Pa", "p_b_Pa"]
    assert sys_c.name == "plant at beta = 300 counts"
    dis = lin.discrete()
    sys_d = dis.to_control()
    assert sys_d.dt == pytest.approx(1 / 91)
    # named in discrete too (a Bode legend reads the name, not sys[0]), states with their units
    assert sys_d.name == "plant at beta = 300 counts, 91 Hz ZOH" and sys_d.state_labels == sys_c.state_labels
    assert sys_d.input_labels == ["v_V"] and sys_d.output_labels == ["beta_counts"]
    assert dis.reduced.to_control().name == "reduced model eq 18 at beta = 300 counts"
    assert models.linearize(300.5).discrete().to_control().name.startswith("plant at beta = 300,5 counts")
    # the discrete state space and the ARMA coefficients describe the same transfer function (to
    # the round-off of the polynomial form, whose poles lie near z = 1)
    w = 2 * np.pi * np.array([0.3, 2.0, 10.0])
    G = np.asarray(control.frequency_response(sys_d, w).complex).ravel()
    z = np.exp(1j * w * dis.Ts)
    k = np.arange(1, len(dis.a) + 1)
    G_arma = (dis.b[None, :] * z[:, None] ** -k).sum(1) / (1 + (dis.a[None, :] * z[:, None] ** -k).sum(1))
    np.testing.assert_allclose(G, G_arma, rtol=1e-6)
    closed = lin.to_control(closed_loop=True)
    np.testing.assert_array_equal(closed.A, lin.A_cl)
    assert closed.input_labels == ["dp_d_Pa"]


def test_linearize_text_gives_each_state_its_unit(capsys):
    from pneumo_cli.cli import main

    assert main(["linearize", "--beta", "600"]) == 0
    lines = {ln.split("=")[0].strip(): ln for ln in capsys.readouterr().out.splitlines() if " = " in ln}
    for state, unit in (("beta", "rad"), ("omega", "rad/s"), ("p_a", "Pa"), ("T_b", "K")):
        assert lines[state].endswith(f" {unit}"), lines[state]
