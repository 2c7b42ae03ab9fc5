import numpy as np
import pytest

from controller import PolynomialCompensator


def test_difference_equation_eq12():
    c = PolynomialCompensator([1.0, -0.5], [2.0, -1.0])
    e = [1.0, 0.0, 0.0, 2.0]
    u = [c.step(x) for x in e]
    # u(k) = 0.5 u(k-1) - 2 e(k) + e(k-1)
    ref, up, ep = [], 0.0, 0.0
    for x in e:
        up = 0.5 * up - 2 * x + ep
        ep = x
        ref.append(up)
    np.testing.assert_allclose(u, ref)


def test_bumpless_switch_keeps_past():
    c = PolynomialCompensator([1.0, -0.5], [2.0, -1.0], history=3)
    us = [c.step(x) for x in (1.0, -1.0, 0.5)]
    # eq. 12, L u = -P e: u(k) = 0.5 u(k-1) - 2 e(k) + e(k-1)
    assert us == [-2.0, 0.5 * -2.0 + 2.0 + 1.0, 0.5 * 2.0 - 1.0 - 1.0]
    u_before = c.output(0.0)
    c.set_coefficients([1.0, -0.5], [2.0, -1.0])
    assert c.output(0.0) == u_before
    c.set_coefficients([1.0, -0.2, 0.1], [1.0, 0.3, 0.2])
    # the new coefficients act on the stored past: e(k-1) = 0.5, e(k-2) = -1, u(k-1), u(k-2)
    expected = -(0.3 * 0.5 + 0.2 * -1.0) - (-0.2 * us[-1] + 0.1 * us[-2])
    assert c.output(0.0) == pytest.approx(expected, rel=1e-15)


def test_limits_and_errors():
    c = PolynomialCompensator([1.0], [100.0], u_limit=10.0)
    assert c.step(-1.0) == 10.0
    with pytest.raises(ValueError, match="l"):
        PolynomialCompensator([0.0], [1.0])
    with pytest.raises(ValueError, match="u_limit"):
        PolynomialCompensator([1.0], [1.0], u_limit=-1)
