import numpy as np
import pytest

from controller import (CommonFactorError, desired_polynomial, reduced_arma, solve_diophantine,
                        sylvester_matrix)


def polymul(x, y):
    return np.convolve(x, y)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_random_coprime_pairs(n):
    rng = np.random.default_rng(n)
    for _ in range(20):
        a = rng.uniform(-1, 1, n)
        b = rng.uniform(-1, 1, n) * 0.05
        a_star = np.concatenate(([1.0], rng.uniform(-0.5, 0.5, 2 * n - 1)))
        l, p, cond = solve_diophantine(a, b, a_star, cond_max=1e10)
        assert l[0] == pytest.approx(1.0, abs=1e-14)
        lhs = polymul(l, np.r_[1.0, a]) + polymul(p, np.r_[0.0, b])
        assert np.max(np.abs(lhs - a_star)) < 1e-12 * max(1.0, cond / 1e3)
        assert np.max(np.abs(lhs - a_star)) < 1e-10


def test_sylvester_structure():
    M = sylvester_matrix([0.5, 0.2], [1.0, 3.0])
    np.testing.assert_array_equal(M, [[1, 0, 0, 0], [0.5, 1, 1, 0], [0.2, 0.5, 3, 1],
                                      [0, 0.2, 0, 3]])


def test_common_factor_raises():
    # A = (1 - 0.5 q^-1)(1 + 0.3 q^-1), B = q^-1 (1 - 0.5 q^-1): common root.
    a = np.convolve([1, -0.5], [1, 0.3])[1:]
    b = np.convolve([1, -0.5], [0.1])
    with pytest.raises(CommonFactorError, match="common factor") as ei:
        solve_diophantine(a, b, [1, -0.5, 0.1, 0.0])
    assert isinstance(ei.value, ValueError)
    with pytest.raises(CommonFactorError):
        solve_diophantine(a, b + [0, 1e-12], [1, -0.5, 0.1, 0.0])


def test_closed_loop_poles_of_known_plant():
    Ts = 1 / 91
    a, b = reduced_arma(1e-4, 0.02, Ts)
    fast = [0.3, 0.2, 0.1]
    a_star = desired_polynomial(3, Ts, 2 * np.pi * 2, 0.7, fast_poles=fast)
    l, p, _ = solve_diophantine(a, b, a_star)
    char = polymul(l, np.r_[1.0, a]) + polymul(p, np.r_[0.0, b])
    np.testing.assert_allclose(char, a_star, atol=1e-12)
    zd = np.exp(complex(-0.7 * 4 * np.pi, 4 * np.pi * np.sqrt(1 - 0.49)) * Ts)
    want = np.sort_complex(np.array([zd, zd.conjugate(), *fast]))
    np.testing.assert_allclose(np.sort_complex(np.roots(char)), want, atol=1e-6)


def test_desired_polynomial_checks():
    c = desired_polynomial(2, 0.01, 10.0, 0.7)
    r = np.roots(c)
    assert len(r) == 3 and np.all(np.abs(r) < 1)
    real = r[np.abs(r.imag) < 1e-12].real
    assert np.all(np.abs(real) < np.abs(r).max())
    with pytest.raises(ValueError, match="Nyquist"):
        desired_polynomial(2, 0.01, 400.0, 0.7)
    with pytest.raises(ValueError, match="fast_poles"):
        desired_polynomial(3, 0.01, 10.0, 0.7, fast_poles=[0.1, 0.2])
    with pytest.raises(ValueError, match="a_star"):
        solve_diophantine([0.1], [1.0], [2.0, 0.1])
