"""The compiled prediction-error estimator (controller/c/pem.c) against its Python oracle
(controller/pem.py's ReferencePEM).

Tolerance: the two do the same IEEE operations in the same order and take exp/expm1 from the same
libm, so on one machine they agree to the last bit (measured: 0 difference everywhere). The tests
still allow 1e-9 relative on the estimates (what issue 24 asks), since only the grid point is
discrete: a last-bit difference in V (another libm, a compiler that contracts a * b + c) could
move the parabolic refinement by ~1e-12 but must never pick another grid point, which is asserted
exactly at every sample. The prediction error (a 6-term dot product, which numpy's BLAS may sum in
another order) gets 1e-12 relative.
"""
import math

import numpy as np
import pytest

from common import ccache, native
from controller import pem_kernel
from controller.adaptive import AdaptiveConfig, AdaptivePolePlacement
from controller.arma import ArmaRegressor
from controller.estimators import make_estimator
from controller.lead import design_lead
from controller.pem import DAMPING_GRID, ReferencePEM, damped_arma, settings
from controller.pem_kernel import StructuredPEM

TS = 1.0 / 91.0
J_TRUE, TAU_TRUE = 1.6e-4, 0.0143
RTOL = 1e-9


def _lead_loop_rows(a=0.0, seconds=20.0, offset=0.3, extra=None):
    """(phi(k), y(k+1)) of the plant 1 / (J s (s + a) (tau s + 1)) in the lead loop behind the
    1-count truncating encoder (sine 70 counts, 1 Hz), recorded once and replayed to both."""
    ad, bd = damped_arma(J_TRUE, TAU_TRUE, a, TS)
    lead = design_lead(J_TRUE, TAU_TRUE, TS)
    reg, yh, uh, rows = ArmaRegressor(3), [0.0] * 3, [0.0] * 3, []
    for k in range(int(seconds / TS)):
        y = -float(ad @ yh) + float(bd @ uh)                  # the ARMA of the ZOH plant
        ym = math.floor(600.0 + offset + y)
        if k > 0:
            rows.append((reg.phi.copy(), float(ym)))
        u = lead.step(ym - (600.0 + 70.0 * math.sin(2 * math.pi * k * TS)))
        if extra is not None:
            u += extra(k)
        reg.push(ym, u)
        yh, uh = [y] + yh[:2], [u] + uh[:2]
    return rows


def _state(est):
    """(discrete, continuous) results of an estimator after an update."""
    return ((est.grid_index, est.at_bound, est.n_updates),
            (est.tau, est.J_hat, est.damping_rate, *est.theta, *np.diag(est.P), est.prediction_error))


def _replay(rows, **opts):
    """Feed ``rows`` to the oracle and the compiled estimator; compare after every update."""
    ref, fast = ReferencePEM(**opts), StructuredPEM(**opts)
    d_ref, d_fast, c_ref, c_fast = [], [], [], []
    for phi, y in rows:
        ref.update(phi, y)
        fast.update(phi, y)
        for est, d, c in ((ref, d_ref, c_ref), (fast, d_fast, c_fast)):
            dk, ck = _state(est)
            d.append(dk)
            c.append(ck)
    d_ref, d_fast, c_ref, c_fast = map(np.array, (d_ref, d_fast, c_ref, c_fast))
    bad = np.flatnonzero(np.any(d_ref != d_fast, axis=1))
    assert bad.size == 0, f"settings {opts}: grid point, at_bound or n_updates differ from sample {bad[:1]}"
    # the estimates to RTOL, the prediction error (last column) to 1e-12
    np.testing.assert_allclose(c_fast[:, :-1], c_ref[:, :-1], rtol=RTOL, atol=0, err_msg=f"settings {opts}")
    np.testing.assert_allclose(c_fast[:, -1], c_ref[:, -1], rtol=1e-12, atol=1e-9, err_msg=f"settings {opts}")
    return ref, fast, {tuple(r[:2]) for r in c_fast}


@pytest.mark.parametrize("damping", [False, True])
@pytest.mark.parametrize("plant_a", [0.0, 8.8])
def test_compiled_equals_the_oracle_on_recorded_lead_loop_data(damping, plant_a):
    """Section 5's plant and the plant with the built-in plant's damping pole (a = 8.8 1/s: the
    a != 0 branch of the model with pem-damped, pem at its bound), 20 s at forgetting 0.999."""
    ref, fast, moved = _replay(_lead_loop_rows(plant_a), damping=damping)
    assert fast.grid_index >= 0 and len(moved) > 100      # estimates were made, and they moved
    np.testing.assert_array_equal(np.isfinite(fast.V), np.isfinite(ref.V))
    fin = np.isfinite(ref.V)
    np.testing.assert_allclose(fast.V[fin], ref.V[fin], rtol=RTOL)
    if damping and plant_a:
        assert fast.damping_rate > 0.0                    # the a != 0 model was evaluated


@pytest.mark.parametrize("forgetting", [1.0, 0.98])
def test_compiled_equals_the_oracle_with_other_forgetting_and_random_data(forgetting):
    """Forgetting 1 (no forgetting, min_samples 200) and 0.98 (min_samples 25) on random regressors
    (estimates at every sample, often at a bound or with no valid grid point)."""
    rng = np.random.default_rng(5)
    rows = [(rng.standard_normal(6), float(rng.standard_normal())) for _ in range(600)]
    _replay(rows, damping=True, forgetting=forgetting)
    _replay(_lead_loop_rows(8.8, seconds=8.0), damping=True, forgetting=forgetting)


def test_compiled_equals_the_oracle_at_a_search_bound_and_other_settings():
    """A tau range that excludes the true tau: both end on the bound; a coarse grid, another f_c,
    explicit warmup and min_samples."""
    rows = _lead_loop_rows(0.0, seconds=12.0)
    ref, fast, _ = _replay(rows, tau_bounds=(0.1 * TS, 0.5 * TS))
    assert fast.at_bound and fast.tau == pytest.approx(0.5 * TS, rel=0.01)
    _replay(rows, damping=True, grid=9, f_c=2.5, warmup=10, min_samples=50.0, tau0=0.02, J0=1e-4)


def test_reset_and_two_estimators_share_nothing():
    """reset() is a fresh start; two estimators updated alternately equal one alone (no globals)."""
    rows = _lead_loop_rows(8.8, seconds=6.0)
    a, b, alone = (StructuredPEM(damping=True) for _ in range(3))
    for phi, y in rows:
        a.update(phi, y)
        b.update(-phi, y + 1.0)
        alone.update(phi, y)
    np.testing.assert_array_equal(a.theta, alone.theta)
    assert a.grid_index == alone.grid_index and a.grid_index >= 0
    a.reset()
    fresh = StructuredPEM(damping=True)
    np.testing.assert_array_equal(a.theta, fresh.theta)
    assert (a.n_updates, a.grid_index, a.trace, a.tau) == (0, -1, 2.0, 0.01)
    for phi, y in rows:
        a.update(phi, y)
    np.testing.assert_array_equal(a.theta, alone.theta)


def test_grid_and_defaults_are_the_oracles():
    """C's log grid is numpy.linspace's bit for bit, its damping grid DAMPING_GRID, and its own
    defaults (warmup, min_samples < 0: for an FMU that has no Python) those of controller/pem.py."""
    ffi, lib = pem_kernel.load()
    for lam in (0.999, 0.98, 1.0):
        cfg = settings(forgetting=lam, damping=True)
        c = ffi.new("PemSettings *")
        c.Ts, c.forgetting, c.P0, c.tau0, c.J0 = cfg.Ts, cfg.forgetting, cfg.P0, cfg.tau0, cfg.J0
        c.tau_lo, c.tau_hi = cfg.tau_bounds
        c.grid, c.f_c, c.n_damp = len(cfg.xs), cfg.f_c, len(DAMPING_GRID)
        c.damp[0:len(DAMPING_GRID)] = DAMPING_GRID
        c.warmup, c.min_samples = -1, -1.0
        st = ffi.new("PemState *")
        assert lib.pem_init(st, c) == lib.PEM_OK
        assert (st.warmup, st.min_samples, st.f) == (cfg.warmup, cfg.min_samples, cfg.f)
        assert list(st.xs[0:st.nx]) == list(cfg.xs) and list(st.ad[0:st.na]) == list(DAMPING_GRID)
        c.grid = lib.PEM_MAX_TAU + 1
        assert lib.pem_init(st, c) == lib.PEM_E_GRID
        c.grid, c.tau_lo = 121, -1.0
        assert lib.pem_init(st, c) == lib.PEM_E_TAU_BOUNDS


def test_model_is_damped_arma():
    """pem_model against damped_arma (itself checked against scipy's ZOH in test_estimators.py),
    including a = 0 (eq. 18) and a -> 1 / tau (the other branch of the step response)."""
    fast = StructuredPEM(damping=True)
    for J, tau, a in ((1.6e-4, 0.0143, 8.8), (1.6e-4, 0.0143, 0.0), (1e-4, 0.0011, 30.0),
                      (2e-4, 0.05, 20.0 * (1 + 1e-8)), (1.6e-4, 0.1, 1e-7)):
        np.testing.assert_allclose(fast.model(tau, J, a), np.concatenate(damped_arma(J, tau, a, TS)),
                                   rtol=RTOL, atol=0)


def test_the_run_path_uses_the_compiled_estimator_and_the_closed_loop_is_unchanged(monkeypatch):
    """make_estimator's "robust", "pem-damped" and "pem" are compiled; the adaptive controller in
    closed loop on section 5's plant gives the same outputs with the compiled estimator as with
    the oracle."""
    for name in ("robust", "pem-damped", "pem"):
        assert type(make_estimator(name, 3, TS, forgetting=0.999)) is StructuredPEM

    def run():
        ctrl = AdaptivePolePlacement(AdaptiveConfig(n=3, forgetting=0.999, switch_time=4.0, estimator="robust",
                                                    wn=12.566)).setup()
        ad, bd = damped_arma(J_TRUE, TAU_TRUE, 8.8, TS)
        yh, uh, out = [0.0] * 3, [0.0] * 3, []
        for k in range(int(8.0 / TS)):
            y = -float(ad @ yh) + float(bd @ uh)
            u = ctrl.step(k * TS, math.floor(600.3 + y), 600.0 + 70.0 * math.sin(2 * math.pi * k * TS))
            yh, uh = [y] + yh[:2], [u] + uh[:2]
            out.append(u)
        return np.array(out), ctrl

    u_fast, c_fast = run()
    monkeypatch.setattr(pem_kernel, "StructuredPEM", ReferencePEM)  # make_estimator imports it when asked
    u_ref, c_ref = run()
    assert type(c_ref.rls) is ReferencePEM and type(c_fast.rls) is StructuredPEM
    assert c_fast.status["n_updates"] > 300
    np.testing.assert_allclose(u_fast, u_ref, rtol=RTOL, atol=1e-12)


def test_regressor_of_another_type_and_bad_settings():
    """A list or float32 regressor is converted (not read as raw bytes); a wrong length, a grid
    beyond the C struct's size and the oracle's bad settings are one-line ValueErrors."""
    rows = _lead_loop_rows(0.0, seconds=5.0)
    a, b = StructuredPEM(), StructuredPEM()
    for phi, y in rows:
        a.update(phi, y)
        b.update(list(phi), y)
    np.testing.assert_array_equal(a.theta, b.theta)
    with pytest.raises(ValueError, match="phi must have 6 entries"):
        a.update(np.zeros(4), 1.0)
    with pytest.raises(ValueError, match="grid must be <= 170 points"):
        StructuredPEM(grid=200, damping=True)
    StructuredPEM(grid=200)                               # 200 tau points alone fit
    for bad, match in (({"n": 2}, "third order"), ({"f_c": 100.0}, "f_c"), ({"tau_bounds": (0.02, 0.01)},
                                                                             "tau_bounds"),
                       ({"J0": 0.0}, "J0"), ({"forgetting": 1.5}, "forgetting")):
        for cls in (StructuredPEM, ReferencePEM):
            with pytest.raises(ValueError, match=match):
                cls(**bad)


def test_no_compiler_and_no_prebuilt_copy_is_a_clear_error(tmp_path, monkeypatch):
    """Without a C compiler and without a prebuilt library the estimator raises CBuildError naming
    itself and what to install; there is no silent Python fallback."""
    monkeypatch.setattr(native, "_LOADED", {})
    monkeypatch.setattr(ccache, "PREBUILT_DIR", tmp_path / "no-prebuilt")
    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(ccache.CBuildError, match="the prediction-error estimator.*install gcc"):
        make_estimator("robust", 3, TS, forgetting=0.999)
