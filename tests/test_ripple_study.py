"""The ripple study (studies/ripple_study.py) and the plant options it adds, all off by default:
valve overlap (negative valve_underlap) with its trim, Stribeck friction, tube dead volume."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from models import arm
from models.errors import TrimError
from models.parameters import ParameterSet, describe
from models.plant import build_plant
from models.simulate import simulate
from models.trim import find_trim

OVERLAP = {"valve_underlap": -0.02}


# ---------------------------------------------------------------- defaults are off

def test_new_parameters_default_to_the_paper_plant():
    assert describe("friction_static_ratio").value == 1.0
    assert describe("valve_underlap").value == 0.01 and describe("valve_underlap").lo < 0
    for name in ("friction_static_ratio", "friction_stribeck_velocity"):
        p = describe(name)
        assert p.unit and p.description and "Armstrong-Helouvry" in p.source


def test_stribeck_off_is_exactly_the_viscous_coulomb_friction():
    v = ca.SX.sym("v")
    params = ParameterSet.paper()
    P = dict(params.values)
    got = ca.Function("f", [v], [arm.friction_force(v, P)])
    # the force before the Stribeck option: viscous + tanh-smoothed Coulomb, tanh written with one exp
    x2 = ca.fmin(ca.fmax(2.0 * v / P["friction_v_s"], -80.0), 80.0)
    ref = ca.Function("r", [v], [P["friction_viscous"] * v + P["friction_coulomb"] * (1.0 - 2.0 / (ca.exp(x2) + 1.0))])
    for x in np.r_[-1.0, -0.05, -1e-3, -1e-9, 0.0, 1e-9, 1e-4, 0.01, 0.3, 50.0]:
        assert float(got(x)) == float(ref(x)), x


def test_stribeck_on_raises_the_low_speed_friction_only():
    P = dict(ParameterSet.paper().with_overrides({"friction_static_ratio": 2.0}).values)
    P0 = dict(ParameterSet.paper().values)
    f = lambda P, v: float(arm.friction_force(ca.DM(v), P))  # noqa: E731
    vs = P["friction_stribeck_velocity"]
    assert f(P, 0.2 * vs) > 1.5 * f(P0, 0.2 * vs)                 # near rest: up to 2x the Coulomb part
    assert f(P, 20 * vs) == pytest.approx(f(P0, 20 * vs), rel=1e-12)  # far above v_str: unchanged
    assert f(P, -0.2 * vs) == pytest.approx(-f(P, 0.2 * vs))        # odd


# ---------------------------------------------------------------- each option changes the plant

@pytest.mark.parametrize("overrides, x_extra, u", [
    ({"friction_static_ratio": 2.0}, {"omega": 0.05}, 0.0),       # slow motion: friction differs
    ({"valve_underlap": -0.01}, {}, 0.05),                          # inside the dead band: no flow
    ({"x_dead_a": 0.01, "x_dead_b": 0.01}, {"omega": 0.5}, 0.5),    # larger volumes: slower pressures
])
def test_each_option_changes_the_plant_when_on(overrides, x_extra, u):
    base = ParameterSet.paper()
    model = build_plant(base.options)
    tr = find_trim(600, base, model)
    x = dict(tr.x_si, **x_extra)
    xs = [x[n] for n in model.state_names]
    on = base.with_overrides(overrides)
    d0, d1 = model.rhs_si(xs, u, base), model.rhs_si(xs, u, on)
    assert not np.allclose(d0, d1, rtol=1e-6, atol=0)


def test_overlap_closes_every_edge_in_the_band_and_opens_beyond():
    from models.valve import port_areas

    P = dict(ParameterSet.paper().with_overrides(OVERLAP).values)
    assert all(float(a) == 0.0 for a in port_areas(ca.DM(0.015), P))
    a_sa, a_ae, a_sb, a_be = (float(a) for a in port_areas(ca.DM(0.03), P))
    assert a_sa == pytest.approx(0.01 * P["valve_area_max"]) and a_be == a_sa and a_ae == a_sb == 0.0


# ---------------------------------------------------------------- trim with an overlap

@pytest.mark.parametrize("thermo", ["full", "isothermal"])
def test_trim_with_overlap_has_small_residual_and_holds_the_load(thermo):
    params = ParameterSet.paper().with_overrides(OVERLAP, thermo=thermo)
    model = build_plant(params.options)
    tr = find_trim(600, params, model)
    ref = find_trim(600, ParameterSet.paper().with_overrides(thermo=thermo))
    assert tr.u == 0.0 and tr.residual < 1e-9
    assert tr.dp == pytest.approx(ref.dp, rel=1e-12)      # the force balance of the band-free trim
    # held: 0.5 s from the trim at the trim voltage, the arm does not move
    t = np.linspace(0.0, 0.5, 51)
    sim = simulate(t, np.full(50, tr.u), tr.z, params, model=model)
    assert np.max(np.abs(sim.outputs["beta"] - sim.outputs["beta"][0])) < 1e-9
    assert np.max(np.abs(sim.outputs["dp"] - tr.dp)) < 1e-3


def test_trim_with_overlap_and_leakage_puts_the_spool_beyond_the_band():
    params = ParameterSet.paper().with_overrides({"valve_underlap": -0.02, "valve_leak_area": 2e-8})
    model = build_plant(params.options)
    tr = find_trim(600, params, model)
    assert tr.residual < 1e-9
    assert 0.02 < abs(tr.u) / params["valve_u_max"] < 0.03   # just past the band edge
    t = np.linspace(0.0, 0.5, 51)
    sim = simulate(t, np.full(50, tr.u), tr.z, params, model=model)
    assert np.max(np.abs(sim.outputs["beta"] - sim.outputs["beta"][0])) < 1e-7


def test_trim_with_overlap_refuses_a_load_it_cannot_hold():
    params = ParameterSet.paper().with_overrides({"valve_underlap": -0.02, "m_arm": 2000.0, "l1": 0.3})
    with pytest.raises(TrimError, match="trim"):
        find_trim(600, params)


def test_modelica_export_carries_the_new_options():
    from models.modelica import modelica_text

    params = ParameterSet.paper().with_overrides({"friction_static_ratio": 2.0, "valve_underlap": -0.02})
    text = modelica_text(params)
    assert 'parameter Real friction_static_ratio(unit="1", min=1.0, max=10.0) = 2.0' in text
    assert 'parameter Real valve_underlap(unit="1", min=-0.2, max=0.5) = -0.02' in text
    assert "friction_stribeck_velocity)^2)" in text


def test_rumoca_matches_the_reference_with_overlap_and_stribeck():
    rumoca = pytest.importorskip("rumoca")
    from models.modelica import modelica_text

    params = ParameterSet.paper().with_overrides({"friction_static_ratio": 2.0, "valve_underlap": -0.02})
    plant = build_plant(params.options)
    tr = find_trim(600, params, plant)
    u = 0.4   # beyond the 0.2 V band: the arm moves, slowly at first (the Stribeck range)
    harness = f"\nmodel Check\n  PneumaticArm arm;\nequation\n  arm.u_valve = {u!r};\nend Check;\n"
    m = rumoca.Session().loads(modelica_text(params) + harness, model="Check")
    r = m.simulate((0.0, 0.3), dt=1e-3, config=rumoca.SimConfig(rtol=1e-11, atol=1e-13))
    t = np.asarray(r.time)
    ref = simulate(t, np.full(len(t) - 1, u), tr.z, params, model=plant, rtol=1e-12, atol=1e-14)
    assert np.ptp(ref.outputs["beta"]) > 1e-3
    for n in ("beta", "omega", "p_a", "dp"):
        err = np.max(np.abs(np.asarray(r["arm." + n]) - ref.outputs[n])) / np.max(np.abs(ref.outputs[n]))
        assert err < 1e-6, (n, err)


# ---------------------------------------------------------------- the study

def test_ripple_study_on_a_short_run(tmp_path):
    from studies.ripple_study import ripple_study, spectra_figure, telling, write_csv

    rows, series = ripple_study(["paper plant", "valve overlap 2 %"], overrides={"duration": 9.0},
                                keep_series=True)
    assert [(r["scenario"], r["candidate"]) for r in rows] == [
        ("paper-fig6", "paper plant"), ("paper-fig6", "valve overlap 2 %"),
        ("paper-fig7", "paper plant"), ("paper-fig7", "valve overlap 2 %")]
    for r in rows:
        assert r["status"] == "ok" and r["verdict"] in ("tracks", "degraded", "unstable")
        assert 0.0 <= r["share_above_5Hz"] <= 1.0 and r["dominant_hz"] > 5.0
        assert 0.0 <= r["dominant_share"] <= r["share_above_5Hz"] and r["rms_after_counts"] > 0
    assert rows[2]["nominal"] == 600
    # the overlap changes the run (same controller, another plant)
    assert rows[1]["rms_after_counts"] != rows[0]["rms_after_counts"]
    assert write_csv(rows, tmp_path / "ripple.csv").read_text().count("\n") == 5
    assert spectra_figure(series, telling(rows), tmp_path / "s.png").stat().st_size > 1000


def test_spectrum_measures_find_a_sine():
    from studies.ripple_study import spectrum_measures

    Ts = 1 / 91
    t = np.arange(0, 20, Ts)
    e = 10 * np.sin(2 * math.pi * 1.0 * t) + 1.0 * np.sin(2 * math.pi * 12.0 * t)
    m = spectrum_measures(t, e, Ts)
    assert m["dominant_hz"] == pytest.approx(12.0, abs=0.1)
    assert m["share_above_5Hz"] == pytest.approx(0.01, rel=0.05)
    assert m["dominant_share"] == pytest.approx(m["share_above_5Hz"], rel=0.05)


def test_report_row_is_computed_from_the_rows():
    from studies.report import _ripple_row

    def row(s, c, share, f=5.1):
        return {"scenario": s, "candidate": c, "share_above_5Hz": share, "dominant_hz": f,
                "dominant_share": share / 2, "rms_after_counts": 20.0}

    quiet = [row(s, c, 1e-4) for s in ("paper-fig6", "paper-fig7") for c in ("paper plant", "x")]
    r = _ripple_row(quiet)
    assert r[3] == "not" and "0.01 / 0.01 %" in r[2] and "none of the 2" in r[4]
    loud = quiet[:3] + [row("paper-fig7", "x", 0.05, 14.0)]
    r = _ripple_row(loud)
    assert r[3] == "reproduced" and "x gives a ripple" in r[4] and "5.0 %" in r[4]
