"""The tableaus of the integrator core fmu/c/rosenbrock.h (the CS solver's and the ME driver's).

Each method's (a, c, m, e) form is turned back into the (alpha, Gamma, b, b_hat) form of Hairer &
Wanner (1996, sec. IV.7, eq. 7.4) -- Gamma^-1 = diag(1/gamma) - c, alpha = a Gamma, b = m Gamma,
b_hat = b - e Gamma -- and checked against the order conditions of Rosenbrock methods (Hairer &
Wanner 1996, Table 7.1) for the order of the solution and of the embedded one, against the stage
times alpha_i and the gamma_i of the f_t terms (row sums of alpha and Gamma) stored with the
method, and, for ROS34PW2, against the (alpha, Gamma, b, b_hat) coefficients tabulated by Rang &
Angermann (2005) / PETSc, from which they were converted.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
METHODS = {"RB_RODAS4": ("rodas4", 4, 3), "RB_ROS4L": ("ros4l", 4, 3), "RB_RA3PW": ("ra3pw", 3, 2),
           "RB_RA34PW2": ("ra34pw2", 3, 2)}

_PRINTER = r"""
#include <stdio.h>
#include "rosenbrock.h"
static void show(const RbMethod *m) {
    int i, j, S = RB_MAX_STAGES;
    printf("%s %d %d %d %d %a\n", m->name, m->stages, m->err_order, m->w_method, m->rodas_form, m->gamma);
    for (i = 0; i < S; ++i) for (j = 0; j < S; ++j) printf("%a ", m->a[i][j]);
    printf("\n");
    for (i = 0; i < S; ++i) for (j = 0; j < S; ++j) printf("%a ", m->c[i][j]);
    printf("\n");
    for (i = 0; i < S; ++i) printf("%a ", m->m[i]);
    printf("\n");
    for (i = 0; i < S; ++i) printf("%a ", m->e[i]);
    printf("\n");
    for (i = 0; i < S; ++i) printf("%a ", m->alpha[i]);
    printf("\n");
    for (i = 0; i < S; ++i) printf("%a ", m->gam[i]);
    printf("\n");
    for (i = 0; i < S; ++i) printf("%d ", m->same_arg[i]);
    printf("\n");
}
int main(void) { show(&RB_RODAS4); show(&RB_ROS4L); show(&RB_RA3PW); show(&RB_RA34PW2); return 0; }
"""


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    d = tmp_path_factory.mktemp("rosenbrock")
    (d / "show.c").write_text(_PRINTER)
    exe = d / "show"
    subprocess.run(["gcc", "-std=c99", "-pedantic-errors", "-Wall", "-Werror", "-I", str(ROOT / "fmu" / "c"),
                    str(d / "show.c"), "-o", str(exe), "-lm"], check=True, capture_output=True, text=True)
    lines = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines()
    out = {}
    for k in range(0, len(lines), 8):
        name, s, q, w, rf, g = lines[k].split()
        vec = [np.array([float.fromhex(x) for x in lines[k + i].split()]) for i in range(1, 7)]
        s = int(s)
        out[name] = dict(stages=s, err_order=int(q), w_method=int(w), rodas_form=int(rf), gamma=float.fromhex(g),
                         a=vec[0].reshape(6, 6)[:s, :s], c=vec[1].reshape(6, 6)[:s, :s], m=vec[2][:s], e=vec[3][:s],
                         alpha_i=vec[4][:s], gamma_i=vec[5][:s],
                         same=[int(x) for x in lines[k + 7].split()][:s])
    return out


def classical(t):
    """(alpha, Gamma, b, b_hat) from the stored (a, c, m, e) form."""
    s, g = t["stages"], t["gamma"]
    Gi = np.diag(np.full(s, 1.0 / g)) - t["c"]
    G = np.linalg.inv(Gi)
    alpha = t["a"] @ G
    b = t["m"] @ G
    return alpha, G, b, b - t["e"] @ G


def order_defects(alpha, G, b, g, order):
    """Residuals of the Rosenbrock order conditions up to ``order`` (Hairer & Wanner, Table 7.1),
    with beta_ij = alpha_ij + gamma_ij (j < i)."""
    beta = alpha + np.tril(G, -1)
    a_i = alpha.sum(axis=1)
    bp = beta.sum(axis=1)
    res = [b.sum() - 1.0]
    if order >= 2:
        res.append(b @ bp - (0.5 - g))
    if order >= 3:
        res += [b @ a_i**2 - 1 / 3, b @ (beta @ bp) - (1 / 6 - g + g**2)]
    if order >= 4:
        res += [b @ a_i**3 - 1 / 4, b @ (a_i * (alpha @ bp)) - (1 / 8 - g / 3),
                b @ (beta @ a_i**2) - (1 / 12 - g / 3),
                b @ (beta @ (beta @ bp)) - (1 / 24 - g / 2 + 1.5 * g**2 - g**3)]
    return np.abs(res)


@pytest.mark.parametrize("cname", METHODS)
def test_order_conditions_and_stage_data(tables, cname):
    name, p, phat = METHODS[cname]
    t = tables[name]
    assert t["err_order"] == phat + 1 and t["stages"] == len(t["m"])
    alpha, G, b, bh = classical(t)
    assert np.allclose(np.triu(alpha), 0.0, atol=1e-12), "alpha must be strictly lower triangular"
    assert order_defects(alpha, G, b, t["gamma"], p).max() < 1e-12
    assert order_defects(alpha, G, bh, t["gamma"], phat).max() < 1e-12
    # the embedded solution is of lower order only: the next condition fails for it
    assert order_defects(alpha, G, bh, t["gamma"], phat + 1).max() > 1e-6
    np.testing.assert_allclose(t["alpha_i"], alpha.sum(axis=1), atol=1e-12)
    np.testing.assert_allclose(t["gamma_i"], G.sum(axis=1), atol=1e-12)
    for i, same in enumerate(t["same"]):
        if same:   # a stage that reuses f must have the previous stage's argument
            np.testing.assert_array_equal(t["a"][i], t["a"][i - 1])


def test_rodas_form_is_stiffly_accurate(tables):
    """RODAS4's arithmetic shortcut (rodas_form: last argument = previous argument + k_5, x1 =
    that + k_6, err = k_6) holds for its coefficients."""
    t = tables["rodas4"]
    assert t["rodas_form"] == 1
    a, m, e = t["a"], t["m"], t["e"]
    np.testing.assert_array_equal(a[5, :4], a[4, :4])
    assert a[5, 4] == 1.0
    np.testing.assert_array_equal(m[:5], a[5, :5])
    assert m[5] == 1.0 and e[5] == 1.0 and not e[:5].any()
    assert all(tables[n]["rodas_form"] == 0 for n in ("ros4l", "ra3pw", "ra34pw2"))


# Rang & Angermann (2005), as tabulated in PETSc (src/ts/impls/rosw/rosw.c, TSROSWRA34PW2): gamma,
# alpha, Gamma, b, b_hat (ROS3PW is checked by its order conditions above)
_G34 = 4.3586652150845900e-01
RANG_ANGERMANN = {
    "ra34pw2": (_G34,
                [[0, 0, 0, 0], [8.7173304301691801e-01, 0, 0, 0],
                 [8.4457060015369423e-01, -1.1299064236484185e-01, 0, 0], [0, 0, 1.0, 0]],
                [[_G34, 0, 0, 0], [-8.7173304301691801e-01, _G34, 0, 0],
                 [-9.0338057013044082e-01, 5.4180672388095326e-02, _G34, 0],
                 [2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01, _G34]],
                [2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00, _G34],
                [3.7810903145819369e-01, -9.6042292212423178e-02, 5.0000000000000000e-01, 2.1793326075422950e-01]),
}


def test_w_methods_converted_from_rang_angermann(tables):
    g, alpha, G, b, bh = RANG_ANGERMANN["ra34pw2"]
    t = tables["ra34pw2"]
    a2, G2, b2, bh2 = classical(t)
    assert t["gamma"] == g
    np.testing.assert_allclose(a2, alpha, atol=1e-14)
    np.testing.assert_allclose(G2, G, atol=1e-14)
    np.testing.assert_allclose(b2, b, atol=1e-14)
    np.testing.assert_allclose(bh2, bh, atol=1e-14)
    assert tables["ra34pw2"]["w_method"] == tables["ra3pw"]["w_method"] == 1
    assert tables["rodas4"]["w_method"] == tables["ros4l"]["w_method"] == 0
