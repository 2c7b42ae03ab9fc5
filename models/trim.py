"""Steady operating points (trim) of the plant.

For a requested arm angle the trim is the state at rest (``omega = 0``) where the pressures hold the
arm against gravity, eq. 1 with ``beta'' = 0``: ``F r(beta) = g(beta)``, and every other derivative
vanishes. With an underlapped valve exactly at null both chambers settle to the same pressure, which
cannot hold a load, so the trim also solves for the small valve voltage ``u0`` that keeps the spool
just off null (the paper's "nominal operating point x = 0" up to this offset).

With an overlapped valve (``valve_underlap < 0``, a dead band of ``|valve_underlap|`` on each side of
null) the flow gain at null is zero and Newton on ``u0`` has nothing to work with:

* without leakage (``valve_leak_area = 0``) the chambers are sealed while the spool sits in the band,
  and every pressure pair that satisfies the force balance is an equilibrium. The trim takes
  ``u0 = 0`` (the spool centred), the pressures of the trim of the same plant with the default
  underlap (so that all overlap variants start from the same pressures) and, with the energy
  balance, the wall temperature (no heat flow);
* with leakage the leak alone drives both chambers towards one pressure, so holding the load needs
  the spool just beyond the band; the trim follows the underlapped solution by continuation in
  ``valve_underlap`` down to the requested overlap.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from . import memo
from .errors import TrimError
from .parameters import ParameterSet

if TYPE_CHECKING:
    from .plant import PlantModel

# CasADi and the model (models.plant, models.arm) are imported where a trim is solved: a run whose
# trim and stroke come from the memo needs neither.


@dataclass
class Trim:
    """A steady operating point."""

    beta_counts: float
    z: np.ndarray  # scaled state
    u: float       # valve voltage, V
    x_si: dict[str, float]
    outputs: dict[str, float]
    residual: float

    @property
    def dp(self) -> float:
        return self.outputs["dp"]


def beta_rad(beta_counts: float, params: ParameterSet) -> float:
    return beta_counts * params.rad_per_count


def stroke_range_counts(params: ParameterSet) -> tuple[float, float]:
    """Arm angles (counts) at which the piston reaches 0 and ``stroke`` (two Newton rootfinders,
    kept on disk per parameter set: :mod:`models.memo`)."""
    return memo.memoized("stroke", memo.params_key(params), lambda: _stroke_range_counts(params), tuple, tuple)


def _stroke_range_counts(params: ParameterSet) -> tuple[float, float]:
    import casadi as ca

    from . import arm
    from .plant import parameter_symbols

    b = ca.SX.sym("b")
    p, P = parameter_symbols()
    xp = ca.Function("xp", [b, p], [arm.piston_position(b, P)])
    pv = params.vector()
    out: list[float] = []
    for target in (0.0, params["stroke"]):
        g = ca.Function("g", [b, p], [xp(b, p) - target])
        rf = ca.rootfinder("rf", "newton", g, {"abstol": 1e-14})
        out.append(float(rf(beta_rad(params["beta_mid_counts"], params), pv)) / params.rad_per_count)
    lo, hi = sorted(out)
    return lo, hi


def check_beta(beta_counts: float, params: ParameterSet, margin: float = 0.02) -> None:
    """Refuse an angle outside the stroke (with a margin of ``margin`` x stroke at each end)."""
    lo, hi = stroke_range_counts(params)
    span = hi - lo
    lo_ok, hi_ok = lo + margin * span, hi - margin * span
    if not (lo_ok <= beta_counts <= hi_ok):
        raise TrimError(
            f"beta = {beta_counts:g} counts is outside the usable stroke [{lo_ok:.0f}, {hi_ok:.0f}] counts "
            f"(the piston reaches its end stops at {lo:.0f} and {hi:.0f} counts)"
        )


def find_trim(beta_counts: float, params: ParameterSet | None = None, model: PlantModel | None = None,
              tol: float = 1e-10) -> Trim:
    """Solve for the steady state at ``beta_counts`` with a CasADi Newton rootfinder (for an
    overlapped valve: the dead-band equilibrium or a continuation, see the module docstring).

    With the model of ``params.options`` (``model`` not given) the trim is kept on disk per angle,
    tolerance and parameter set (:mod:`models.memo`): a repeated call reads it back, bit for bit.

    Raises
    ------
    TrimError
        if ``beta_counts`` is outside the stroke or Newton does not converge to a physical point.
    """
    params = params or ParameterSet.paper()
    if model is None:
        key = f"beta={beta_counts!r}:{type(beta_counts).__name__};tol={tol!r};{memo.params_key(params)}"
        return memo.memoized("trim", key, lambda: _find_trim(beta_counts, params, default_model(params), tol),
                             trim_fields, lambda d: Trim(**d))
    return _find_trim(beta_counts, params, model, tol)


def default_model(params: ParameterSet) -> PlantModel:
    """The CasADi plant of ``params.options`` (:func:`models.plant.build_plant`, built once per options)."""
    from .plant import build_plant

    return build_plant(params.options)


def trim_fields(tr: Trim) -> dict:
    """The fields of ``tr`` by name (what :mod:`models.memo` keeps; ``Trim(**fields)`` again)."""
    return dict(vars(tr))


def _find_trim(beta_counts: float, params: ParameterSet, model: PlantModel, tol: float) -> Trim:
    check_beta(beta_counts, params)
    lap = params["valve_underlap"]
    if lap > 0.0:
        return _finish(beta_counts, params, model, _newton(beta_counts, params, model, tol, _guess(beta_counts, params, model)))
    if params["valve_leak_area"] == 0.0:
        return _dead_band_trim(beta_counts, params, model, tol)
    return _continuation_trim(beta_counts, params, model, tol)


#: Underlap from which the continuation to an overlap starts, and its step.
_LAP_START = 0.01
_LAP_STEP = 0.0025


def _problem(beta_counts, params, model):
    """The residual ``g(w, p)`` of the steady state, ``w = [z[2:], u/u_max]``."""
    import casadi as ca

    nx = model.nx
    beta = beta_rad(beta_counts, params)
    w = ca.SX.sym("w", nx - 1)
    p = ca.SX.sym("p", len(params.vector()))
    z = ca.vertcat(beta, 0.0, w[: nx - 2])
    u = w[nx - 2] * params["valve_u_max"]
    return ca.Function("g", [w, p], [model.f(z, u, p)[1:]])


def _guess(beta_counts, params, model):
    """Mean pressure halfway, difference from the static force balance, spool at null."""
    import casadi as ca

    from . import arm

    nx = model.nx
    beta = beta_rad(beta_counts, params)
    p = ca.SX.sym("p", len(params.vector()))
    pv = params.vector()
    xp = {n: i for i, n in enumerate(model.state_names)}
    guess = np.zeros(nx - 1)
    torque = float(ca.Function("t", [p], [arm.gravity_torque(beta, _named(p))])(pv))
    r = float(ca.Function("r", [p], [arm.moment_arm(beta, _named(p))])(pv))
    dp = torque / r / (0.5 * (params["A_a"] + params["A_b"]))
    pm = 0.5 * (params["p_supply"] + params["p_atm"])
    guess[xp["p_a"] - 2] = (pm + dp / 2) / model.scale[xp["p_a"]]
    guess[xp["p_b"] - 2] = (pm - dp / 2) / model.scale[xp["p_b"]]
    for name in ("T_a", "T_b"):
        if name in xp:
            guess[xp[name] - 2] = params["T_supply"] / model.scale[xp[name]]
    return guess


def _newton(beta_counts, params, model, tol, guess):
    import casadi as ca

    g = _problem(beta_counts, params, model)
    try:
        rf = ca.rootfinder("trim", "newton", g, {"abstol": tol, "max_iter": 100, "error_on_fail": True})
        return np.asarray(rf(guess, params.vector())).ravel()
    except RuntimeError as exc:
        raise TrimError(
            f"trim at beta = {beta_counts:g} counts did not converge (Newton: {str(exc).splitlines()[-1][:120]}); "
            "check that p_supply can hold the arm against gravity (m_arm, l1) at this angle"
        ) from None


def _finish(beta_counts, params, model, sol) -> Trim:
    """Check the solution ``w`` and return the :class:`Trim`."""
    nx = model.nx
    beta = beta_rad(beta_counts, params)
    umax = params["valve_u_max"]
    zs = np.concatenate([[beta, 0.0], sol[: nx - 2]])
    u0 = float(sol[nx - 2] * umax)
    resid = float(np.max(np.abs(np.asarray(_problem(beta_counts, params, model)(sol, params.vector())))))
    outs = model.outputs(zs, u0, params)
    if not (resid < 1e-6 and params["p_atm"] < outs["p_b"] < params["p_supply"]
            and params["p_atm"] < outs["p_a"] < params["p_supply"] and abs(u0) < umax):
        raise TrimError(
            f"trim at beta = {beta_counts:g} counts gave no physical steady state "
            f"(p_a = {outs['p_a']:.4g} Pa, p_b = {outs['p_b']:.4g} Pa, u0 = {u0:.3g} V, residual {resid:.2g}): "
            "the supply pressure cannot hold the arm against gravity here; raise p_supply or lower m_arm"
        )
    x_si = dict(zip(model.state_names, model.to_si(zs)))
    return Trim(beta_counts, zs, u0, x_si, outs, resid)


def _dead_band_trim(beta_counts, params, model, tol) -> Trim:
    """Overlap without leakage: spool centred in the band, sealed chambers at the pressures of the
    default-underlap trim (they satisfy the force balance, which depends on the pressures only)."""
    from .parameters import describe

    ref = find_trim(beta_counts, params.with_overrides({"valve_underlap": describe("valve_underlap").value}),
                    model, tol)
    xp = {n: i for i, n in enumerate(model.state_names)}
    sol = np.asarray(ref.z[2:], dtype=float).copy()
    if params.options.thermo == "full":   # no heat flow only at the wall temperature
        for name in ("T_a", "T_b"):
            sol[xp[name] - 2] = params["T_wall"] / model.scale[xp[name]]
    for name in ("spool", "spool_rate"):
        if name in xp:
            sol[xp[name] - 2] = 0.0
    sol = np.append(sol, 0.0)   # u0 = 0
    try:
        return _finish(beta_counts, params, model, sol)
    except TrimError as exc:
        raise TrimError(f"dead-band trim (valve_underlap = {params['valve_underlap']:g}, no leakage): {exc}") from None


def _continuation_trim(beta_counts, params, model, tol) -> Trim:
    """Overlap (or zero lap) with leakage: follow the trim from ``_LAP_START`` underlap down to the
    requested lap, shifting the spool guess with the band edge at each step."""
    target = params["valve_underlap"]
    n = max(1, int(np.ceil((_LAP_START - target) / _LAP_STEP)))
    laps = np.linspace(_LAP_START, target, n + 1)
    guess = _guess(beta_counts, params, model)
    prev = laps[0]
    for lap in laps:
        step = params.with_overrides({"valve_underlap": float(lap)})
        if lap < prev and guess[-1] != 0.0:   # beyond the band edge the spool follows it
            guess[-1] += np.sign(guess[-1]) * (prev - lap)
        try:
            guess = _newton(beta_counts, step, model, tol, guess)
        except TrimError:
            raise TrimError(
                f"trim at beta = {beta_counts:g} counts with valve_underlap = {target:g} and valve_leak_area = "
                f"{params['valve_leak_area']:g} m2: the continuation from {_LAP_START:g} underlap failed at "
                f"{lap:.4g}; no steady state holds the load with this overlap and leakage"
            ) from None
        prev = lap
    return _finish(beta_counts, params, model, guess)


def _named(p):
    from .parameters import PAPER_PARAMETERS

    return {par.name: p[i] for i, par in enumerate(PAPER_PARAMETERS)}
