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
    assert sys_c.input_labels == ["u_valve"] and sys_c.output_labels == ["beta", "dp"]
    dis = lin.discrete()
    sys_d = dis.to_control()
    assert sys_d.dt == pytest.approx(1 / 91)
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
    assert closed.input_labels == ["dp_d"]
