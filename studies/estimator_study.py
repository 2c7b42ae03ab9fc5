"""Study: identification through a quantising encoder, estimator by estimator.

The estimators of :mod:`controller.estimators` run passively in the paper's identification set-up
(section 5, Fig. 3): the plant in closed loop with the fixed lead compensator, the estimator fed
with the encoder reading and the controller output (eq. 14), so that bias and wandering of the
estimates are measured with the loop unchanged. Plants, simulated exactly in discrete time
(zero-order hold, the project's :class:`~controller.quantizers.Encoder` and 12-bit
:class:`~controller.quantizers.DAC`):

* ``section5``: the third-order model of section 5 (``ReducedModel(J_hat, tau, Ts)``, eq. 18)
  with ``J_hat`` and ``tau`` of the built-in plant linearised at ``beta = 600`` (midstroke);
* ``builtin``: the built-in plant linearised at ``beta = 600`` (``discretize(linearize(600))``,
  order 6, pressure loop closed).

Metrics over the second half of each run (the estimator has settled): with ``G`` the exact ZOH
model and ``G_hat(t)`` the estimate at time ``t``, at the frequencies ``FREQS_HZ``,

* ``fr_bias``: RMS over the frequencies of ``|mean_t G_hat - G| / |G|``;
* ``fr_wander``: RMS over the frequencies of ``std_t |G_hat - G| / |G|``;
* ``coef_bias``, ``coef_wander`` (order 3 on ``section5`` only, where the true coefficients exist):
  ``max_i |mean_t theta_i - theta_i|`` and ``max_i std_t theta_i`` over the ``a_i``.

``closed_loop()`` runs a scenario (default ``paper-order3``) with each estimator in the adaptive
controller through :class:`cosim.master.Master` on the built-in plant FMU.

``exact_plant()`` is issue 19's test: each estimator in the adaptive order-3 loop on the exact
section-5 plant (sine plus square reference), with its errors in ``tau``, ``J_hat`` and ``a_i``,
the time at a bound of its search range and with ``trace P`` past its limit, and the RMS tracking
error (``exact_plant.csv``).

Run: ``python -m studies.estimator_study --out DIR [--duration 40] [--closed-loop 60]``; writes
``estimator_study.csv``, ``estimator_study.png``, ``exact_plant.csv`` and, with ``--closed-loop``,
``closed_loop.csv``.
"""
from __future__ import annotations

import argparse
import math
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from common.atomic import atomic_write_csv, save_figure
from common.constants import TS
from controller.arma import ArmaRegressor, reduced_arma
from controller.estimators import make_estimator
from controller.health import at_bound, trace_limit
from controller.lead import design_lead, loop_frequency_response
from controller.quantizers import DAC, Encoder

__all__ = ["StudyCase", "CaseRun", "truth", "run_case", "simulate_case", "study", "closed_loop", "exact_plant", "main"]

FREQS_HZ = (0.5, 1.0, 2.0, 4.0, 8.0)
NOMINAL = 600.0
#: damping rate a [1/s] of the "section5-damped" plant: the built-in plant's pole at midstroke
DAMPING = 8.8

#: excitation name -> list of (amplitude [counts], frequency [Hz]) around the nominal 600
EXCITATIONS = {
    "sine": [(70.0, 1.0)],                                      # paper-order3 / Fig. 6-7
    "multisine": [(40.0, 1.0), (15.0, 3.1), (5.0, 7.3), (2.0, 13.7)],
    "sine+square": [(70.0, 1.0)],                               # issue 19's exact-plant test
}
#: excitation name -> list of (amplitude [counts], frequency [Hz]) of square waves added
SQUARES = {"sine+square": [(20.0, 0.3)]}

UNSTRUCTURED = ("rls", "bcls", "iv")
STRUCTURED = ("structured", "structured-ls", "structured-iv", "pem", "pem-damped")


@dataclass(frozen=True)
class StudyCase:
    plant: str = "section5"        # "section5" | "builtin"
    estimator: str = "rls"
    order: int = 3
    resolution: int = 1            # encoder 4000 * resolution counts/rev
    excitation: str = "sine"
    duration: float = 40.0
    seed: int = 0
    encoder_mode: str = "truncate"
    loop: str = "lead"             # "lead": passive estimation; "adaptive": the estimator in
                                   # the adaptive pole placement (switch at 5 s, paper poles)
    forgetting: float | None = None  # None: the estimator's scenario default (0.98; pem 0.999)


_TRUTH: dict[str, tuple] = {}   # plant name -> truth(plant)


def truth(plant: str):
    """``(Ad, Bd, Cd, a, b, J_hat, tau)`` of the plant (counts per D/A volt, deviation states)."""
    if plant in _TRUTH:
        return _TRUTH[plant]
    from models.discretize import ReducedModel, discretize, zoh
    from models.linearization import linearize

    d = discretize(linearize(NOMINAL), TS)
    J_hat, tau = float(d.reduced.J_hat), float(d.reduced.tau)
    if plant == "section5":
        rm = ReducedModel(J_hat, tau, TS)
        A, B, C = rm.state_space()
        Ad, Bd = zoh(A, B, TS)
        a, b = rm.arma()
        out = (Ad, Bd, C, np.asarray(a), np.asarray(b), J_hat, tau)
    elif plant == "section5-damped":
        # section 5's model with the built-in plant's damping pole at midstroke (-8.8 rad/s)
        from controller.pem import damped_arma

        A = np.array([[0.0, 1.0, 0.0], [0.0, -DAMPING, 1.0 / J_hat], [0.0, 0.0, -1.0 / tau]])
        B = np.array([[0.0], [0.0], [1.0 / tau]])
        Ad, Bd = zoh(A, B, TS)
        a, b = damped_arma(J_hat, tau, DAMPING, TS)
        out = (Ad, Bd, np.array([[1.0, 0.0, 0.0]]), a, b, J_hat, tau)
    elif plant == "builtin":
        out = (np.asarray(d.Ad), np.asarray(d.Bd)[:, :1], np.asarray(d.Cd).reshape(1, -1),
               np.asarray(d.a), np.asarray(d.b), J_hat, tau)
    else:
        raise ValueError(f"plant must be 'section5', 'section5-damped' or 'builtin', got {plant!r}")
    _TRUTH[plant] = out
    return out


def _options(name: str, case: StudyCase) -> dict:
    """Noise statistics of the encoder (in counts of the 4000-count scale) for the estimators
    that use them."""
    q = 1.0 / case.resolution
    var, mean = q * q / 12.0, (0.5 * q if case.encoder_mode == "truncate" else 0.0)
    if name == "bcls":
        return dict(noise_var=var, noise_mean=mean)
    if name == "structured":
        return dict(noise_var=var)
    return {}


def _health(est):
    """``(at bound, trace P, tau [s], J_hat)``: the structured estimators' own parameters, else
    :func:`structured_parameters` of the estimate."""
    tau, J = getattr(est, "tau", None), getattr(est, "J_hat", None)
    if tau is None or J is None:
        tau, J = structured_parameters(est.theta) if est.theta.size == 6 else (math.nan, math.nan)
    return (float(at_bound(est)), est.trace, tau, J)


def default_forgetting(name: str) -> float:
    """The forgetting factor the estimator is used with in the scenarios."""
    return 0.999 if name in ("pem", "pem-damped", "robust") else 0.98


@dataclass(frozen=True)
class CaseRun:
    """What :func:`simulate_case` recorded (every ``record_every``-th sample)."""

    t: np.ndarray          # [s]
    thetas: np.ndarray     # the estimates [a1..an, b1..bn] per recorded sample
    errors: np.ndarray     # (t [s], y - y_d [counts]) per sample of an adaptive loop; else empty
    estimator: Any         # the estimator at the end of the run
    health: np.ndarray     # per recorded sample: the estimator's 4 health numbers (_health)


def run_case(case: StudyCase, record_every: int = 5):
    """Simulate one case; returns ``(t, thetas)`` (recorded every ``record_every`` samples)."""
    run = simulate_case(case, record_every)
    return run.t, run.thetas


def simulate_case(case: StudyCase, record_every: int = 5) -> CaseRun:
    """Simulate one case: :class:`CaseRun` (recorded every ``record_every`` samples)."""
    Ad, Bd, Cd, _, _, J_hat, tau = truth(case.plant)
    lead = design_lead(J_hat, tau, TS)          # the scenario's default lead (2 Hz, 45 deg)
    comp = lead._comp
    comp.reset()
    enc = Encoder(4000 * case.resolution, case.encoder_mode)
    dac = DAC(12, -10.0, 10.0)
    rng = np.random.default_rng(case.seed)
    lam = case.forgetting if case.forgetting is not None else default_forgetting(case.estimator)
    est = make_estimator(case.estimator, case.order, TS, forgetting=lam,
                         **_options(case.estimator, case))
    ctrl = None
    if case.loop == "adaptive":
        from controller.adaptive import AdaptiveConfig, AdaptivePolePlacement
        ctrl = AdaptivePolePlacement(AdaptiveConfig(
            n=case.order, Ts=TS, wn=12.566, zeta=0.7, lead=lead, estimator=case.estimator,
            forgetting=lam,
            estimator_options=_options(case.estimator, case))).setup()
        est = ctrl.rls
    elif case.loop != "lead":
        raise ValueError(f"loop must be 'lead' or 'adaptive', got {case.loop!r}")
    errors = []
    reg = ArmaRegressor(case.order)
    m = getattr(est, "reference_lags", 0)
    zref = [0.0] * m
    comps = EXCITATIONS[case.excitation]
    squares = SQUARES.get(case.excitation, [])
    phases = rng.uniform(0.0, 2 * math.pi, len(comps)) if len(comps) > 1 else [0.0]
    offset = rng.uniform(0.0, 1.0)               # sub-count start position: seeds the pattern
    x = np.zeros(Ad.shape[0])
    q_rad = 2 * math.pi / 4000.0
    N = int(round(case.duration / TS))
    ts, thetas, health = [], [], []
    Adl, Bdl, Cdl = Ad, Bd[:, 0], Cd[0]
    for k in range(N + 1):
        t = k * TS
        yd = NOMINAL + sum(A * math.sin(2 * math.pi * f * t + ph) for (A, f), ph in zip(comps, phases))
        for A, f in squares:
            yd += A if math.sin(2 * math.pi * f * t) >= 0 else -A
        y_true = NOMINAL + offset + float(Cdl @ x)
        ym = enc.counts(y_true * q_rad) / case.resolution
        if ctrl is not None:
            u = ctrl.step(t, ym, yd)
            errors.append((t, ym - yd))
            if k > 0 and k % record_every == 0:
                ts.append(t)
                thetas.append(ctrl.theta)
                health.append(_health(est))
            v = dac.quantize(u)
            x = Adl @ x + Bdl * v
            continue
        if k > 0:
            if m:
                th = est.update(reg.phi, ym, zref)
            else:
                th = est.update(reg.phi, ym)
            if k % record_every == 0:
                ts.append(t)
                thetas.append(np.array(th, dtype=float))
                health.append(_health(est))
        u = comp.step(ym - yd)
        v = dac.quantize(u)
        reg.push(ym, u)
        if m:
            zref.insert(0, yd)
            zref.pop()
        x = Adl @ x + Bdl * v
    return CaseRun(np.asarray(ts), np.asarray(thetas), np.asarray(errors).reshape(-1, 2), est,
                   np.asarray(health, dtype=float).reshape(-1, 4))


def metrics(case: StudyCase, t, thetas, errors: np.ndarray | None = None) -> dict:
    """Bias and wandering of the estimates over the second half of the run (module notes);
    ``errors`` (:attr:`CaseRun.errors`) adds the RMS tracking errors of an adaptive loop."""
    _, _, _, a0, b0, _, _ = truth(case.plant)
    n = case.order
    w = 2 * math.pi * np.asarray(FREQS_HZ)
    G = loop_frequency_response(a0, b0, w, TS)
    sel = t >= 0.5 * case.duration
    th = thetas[sel]
    ok = np.all(np.isfinite(th), axis=1)
    th = th[ok]
    out = dict(fr_bias=math.nan, fr_wander=math.nan, coef_bias=math.nan, coef_wander=math.nan,
               rms_before=math.nan, rms_after=math.nan, a_final="", b_final="")
    if th.size == 0:
        return out
    Gh = np.array([loop_frequency_response(r[:n], r[n:], w, TS) for r in th])
    rel = (Gh - G) / np.abs(G)
    out["fr_bias"] = float(np.sqrt(np.mean(np.abs(rel.mean(axis=0)) ** 2)))
    out["fr_wander"] = float(np.sqrt(np.mean(np.abs(rel).std(axis=0) ** 2)))
    if n == a0.size:
        out["coef_bias"] = float(np.max(np.abs(th[:, :n].mean(axis=0) - a0)))
        out["coef_wander"] = float(np.max(th[:, :n].std(axis=0)))
    err = errors
    if case.loop == "adaptive" and err is not None and err.size:
        after = err[:, 0] >= 5.0
        before = (err[:, 0] >= 1.0) & ~after
        out["rms_before"] = float(np.sqrt(np.mean(err[before, 1] ** 2)))
        out["rms_after"] = float(np.sqrt(np.mean(err[after, 1] ** 2)))
    out["a_final"] = " ".join(f"{v:.4g}" for v in th[-1, :n])
    out["b_final"] = " ".join(f"{v:.4g}" for v in th[-1, n:])
    return out


def default_cases(duration: float = 40.0, seed: int = 0, plants=("section5", "builtin"),
                  resolutions=(1, 1000), excitations=("sine", "multisine")):
    """The study grid: unstructured estimators at orders 2, 3, 4; structured ones at order 3."""
    cases = []
    for plant in plants:
        for exc in excitations:
            for res in resolutions:
                for order in (2, 3, 4):
                    names = UNSTRUCTURED + (STRUCTURED if order == 3 else ())
                    for name in names:
                        cases.append(StudyCase(plant, name, order, res, exc, duration, seed))
    # the estimators inside the adaptive loop on the exact section-5 plant (paper-order3 set-up)
    for res in resolutions:
        for name in UNSTRUCTURED + STRUCTURED:
            cases.append(StudyCase("section5", name, 3, res, "sine", duration, seed,
                                   loop="adaptive"))
    return cases


FIELDS = ["plant", "loop", "estimator", "order", "resolution", "excitation", "duration", "seed",
          "fr_bias", "fr_wander", "coef_bias", "coef_wander", "rms_before", "rms_after",
          "a_final", "b_final", "wall_s"]


def study(out_dir, cases=None, plot: bool = True) -> list[dict]:
    """Run ``cases`` (default :func:`default_cases`), write ``estimator_study.csv`` (and
    ``estimator_study.png``) into ``out_dir``; returns the rows."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for case in cases if cases is not None else default_cases():
        t0 = time.perf_counter()
        with np.errstate(all="ignore"):
            run = simulate_case(case)
            mt = metrics(case, run.t, run.thetas, run.errors)
        row = dict(plant=case.plant, loop=case.loop, estimator=case.estimator, order=case.order,
                   resolution=case.resolution, excitation=case.excitation,
                   duration=case.duration, seed=case.seed, **mt,
                   wall_s=round(time.perf_counter() - t0, 2))
        rows.append(row)
    atomic_write_csv(out / "estimator_study.csv", rows, FIELDS)
    if plot:
        _plot(rows, out / "estimator_study.png")
    return rows


def _plot(rows, path):
    from matplotlib.figure import Figure

    plants = sorted({r["plant"] for r in rows})
    excs = sorted({r["excitation"] for r in rows})
    fig = Figure(figsize=(6 * len(excs), 3.6 * len(plants)))
    axes = fig.subplots(len(plants), len(excs), squeeze=False)
    names = list(dict.fromkeys(r["estimator"] for r in rows))
    marks = {1: "o", 1000: "s"}
    for i, pl in enumerate(plants):
        for j, ex in enumerate(excs):
            ax = axes[i][j]
            for r in rows:
                if (r["plant"] != pl or r["excitation"] != ex or r["loop"] != "lead"
                        or not math.isfinite(r["fr_bias"])):
                    continue
                x = names.index(r["estimator"]) + 0.15 * (r["order"] - 3)
                ax.semilogy(x, max(r["fr_bias"], 1e-6), marks.get(r["resolution"], "^"),
                            color=f"C{r['order']}", ms=6, alpha=0.8)
            ax.set_xticks(range(len(names)), names, rotation=30, fontsize=8)
            ax.set_title(f"{pl}, {ex}", fontsize=9)
            ax.set_ylabel("frequency-response bias [-]")
            ax.grid(True, which="both", alpha=0.3)
    from matplotlib.lines import Line2D
    handles = [Line2D([], [], ls="", marker="o", color=f"C{o}", label=f"order {o}") for o in (2, 3, 4)]
    handles += [Line2D([], [], ls="", marker=m, color="k", label=f"{4000 * r} counts/rev")
                for r, m in marks.items()]
    axes[0][0].legend(handles=handles, fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110, tight=False)  # laid out by tight_layout, drawn once as before


def structured_parameters(theta, Ts: float = TS):
    """``(tau [s], J_hat [V s^2/count])`` of section 5's model read from an order-3 ``theta``:
    ``p = -a3``, ``J_hat = 1 / g`` with ``g`` the least-squares fit of ``b = g beta(p)``
    (exact for the structured estimators; a projection for the unstructured ones). ``nan`` when
    ``-a3`` is not in ``(0, 1)``."""
    th = np.asarray(theta, dtype=float)
    p = -th[2]
    if not (0.0 < p < 1.0) or not np.all(np.isfinite(th)):
        return math.nan, math.nan
    tau = -Ts / math.log(p)
    beta = reduced_arma(1.0, tau, Ts)[1]
    g = float(th[3:] @ beta) / float(beta @ beta)
    return tau, (1.0 / g if g > 0 else math.nan)


#: cases of the exact-plant comparison (issue 19): (estimator, forgetting or None for its
#: scenario default, order); the order-2 RLS is paper-fig7's design, for the tracking comparison
EXACT_ESTIMATORS = (("rls", None, 3), ("bcls", None, 3), ("iv", None, 3), ("structured", None, 3),
                    ("structured", 0.999, 3), ("structured-ls", None, 3), ("structured-iv", None, 3),
                    ("structured-iv", 0.999, 3), ("pem", None, 3), ("pem-damped", None, 3),
                    ("rls", None, 2))
#: the cases on the damped plant (section 5's model misses the damping: pem sits at its bound)
DAMPED_ESTIMATORS = (("structured", None, 3), ("pem", None, 3), ("pem-damped", None, 3), ("rls", None, 2))
EXACT_FIELDS = ["plant", "estimator", "order", "forgetting", "seed", "tau_ms", "tau_err_pct", "J_hat",
                "J_err_pct", "tau_worst_pct", "J_worst_pct", "a_err_pct", "at_bound_pct", "trace_over_limit_pct", "rms_after",
                "rms_before", "within_5pct", "wall_s"]


def exact_plant(estimators=EXACT_ESTIMATORS, duration: float = 30.0, seed: int = 0,
                window: float = 10.0, plant: str = "section5") -> list[dict]:
    """Issue 19's test: each estimator in the adaptive loop on the exact section-5 plant.

    The plant is :func:`truth` ``("section5")`` (``J_hat`` and ``tau`` of the built-in plant at
    midstroke: 1.608e-4 V s^2/count, 14.32 ms), simulated by the exact ZOH of its state space
    (:func:`models.discretize.zoh`, independent of the estimators' eq. 18), behind the 1-count
    truncating encoder and the 12-bit D/A; reference: sine 70 counts at 1 Hz plus square
    20 counts at 0.3 Hz about 600; lead until 5 s, then pole placement at wn = 12.566 rad/s,
    zeta = 0.7. Over the last ``window`` seconds: mean ``tau`` and ``J_hat`` errors (the
    structured estimators' own, else :func:`structured_parameters`) and their worst recorded
    sample (every 5th), the largest relative error of the mean ``a_i`` (order 3), the % of time
    at a bound of the search range and with ``trace P`` above its limit
    (:func:`controller.health.trace_limit`); RMS tracking error after (and before) the switch.
    ``estimators``: names or ``(name, forgetting, order)`` tuples
    (``forgetting=None``: the scenario default, :func:`default_forgetting`). ``plant =
    "section5-damped"``: the same with the damping rate :data:`DAMPING` (``a_i`` against its
    model, ``tau`` and ``J_hat`` against the same truth).
    """
    _, _, _, a0, _, J0, tau0 = truth(plant)
    rows = []
    for item in estimators:
        name, lam, order = (item, None, 3) if isinstance(item, str) else item
        case = StudyCase(plant, name, order, 1, "sine+square", duration, seed, loop="adaptive",
                         forgetting=lam)
        t0 = time.perf_counter()
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)     # nan means of non-section-5 models
            run = simulate_case(case)
            wall = time.perf_counter() - t0
            t, th, est, hl, err = run.t, run.thetas, run.estimator, run.health, run.errors
            sel = t >= duration - window
            tau, J = float(np.nanmean(hl[sel, 2])), float(np.nanmean(hl[sel, 3]))
            # the worst recorded sample of the window (nan counts as worst)
            tw = np.where(np.isfinite(hl[sel, 2]), np.abs(hl[sel, 2] / tau0 - 1), np.inf)
            jw = np.where(np.isfinite(hl[sel, 3]), np.abs(hl[sel, 3] / J0 - 1), np.inf)
            tau_worst, J_worst = 100 * float(np.max(tw)), 100 * float(np.max(jw))
            a_err = (float(np.max(np.abs(np.nanmean(th[sel, :3], axis=0) - a0) / np.abs(a0)))
                     if order == 3 else math.nan)
        after = err[:, 0] >= 5.0
        before = (err[:, 0] >= 1.0) & ~after
        te, je = 100 * (tau / tau0 - 1), 100 * (J / J0 - 1)
        rows.append(dict(
            plant=plant, estimator=name, order=order, forgetting=lam if lam is not None else default_forgetting(name),
            seed=seed, tau_ms=1e3 * tau, tau_err_pct=te, J_hat=J, J_err_pct=je, a_err_pct=100 * a_err,
            at_bound_pct=100 * float(np.mean(hl[sel, 0])),
            trace_over_limit_pct=100 * float(np.mean(~(hl[sel, 1] <= trace_limit(est)))),
            rms_after=float(np.sqrt(np.mean(err[after, 1] ** 2))),
            rms_before=float(np.sqrt(np.mean(err[before, 1] ** 2))),
            tau_worst_pct=tau_worst, J_worst_pct=J_worst,
            within_5pct=bool(tau_worst < 5 and J_worst < 5 and 100 * a_err < 5),
            wall_s=round(wall, 2)))
    return rows


def closed_loop(estimators=("rls", "robust"), duration: float = 60.0, scenario: str = "paper-order3",
                out_dir=None, **config) -> list[dict]:
    """Run ``scenario`` (built-in plant FMU) with each estimator in the adaptive controller.

    Returns rows with the RMS tracking error before / after the switch (``cosim.summary``), the
    stability flag and the final estimate; ``config`` overrides further ``AdaptiveConfig`` fields.
    """
    from controller.adaptive import AdaptivePolePlacement
    from cosim.master import Master
    from cosim.scenario import load_scenario
    from cosim.summary import compute_summary

    sc = load_scenario(scenario).model_copy(update={"duration": float(duration)})
    rows = []
    for name in estimators:
        m = Master(sc).setup()
        base = m.controller
        if not isinstance(base, AdaptivePolePlacement):
            raise ValueError(f"scenario '{scenario}' has controller.kind = '{sc.controller.kind}': the estimator "
                             "comparison swaps the estimator of an adaptive one; give such a scenario")
        cfg = replace(base.config, estimator=name, **{"forgetting": default_forgetting(name), **config})
        ctrl = AdaptivePolePlacement(cfg).setup()
        m.controller = ctrl
        res = m.run()
        s = compute_summary(res)
        est = ctrl.rls
        rows.append(dict(scenario=scenario, estimator=name, duration=duration, seed=sc.seed,
                         status=res.status,
                         rms_before=s["rms_error_before_counts"],
                         rms_after=s["rms_error_after_counts"], stable=s["stable"],
                         theta=" ".join(f"{v:.4g}" for v in ctrl.theta),
                         tau_ms=getattr(est, "tau", math.nan) * 1e3,
                         J_hat=getattr(est, "J_hat", math.nan),
                         **{k: v for k, v in config.items()}))
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_csv(out / "closed_loop.csv", rows)
    return rows


def format_exact(rows) -> str:
    """The exact-plant table (:func:`exact_plant`) as text."""
    plant = rows[0]["plant"] if rows else "section5"
    lines = [f"exact {plant} plant, adaptive loop, last 10 s (errors against J_hat 1.608e-4, "
             "tau 14.32 ms" + (f", a = {DAMPING} 1/s" if plant != "section5" else "") + "):",
             f"{'estimator':14s} {'n':>2s} {'lambda':>6s} {'tau ms':>8s} {'tau %':>8s} {'J_hat %':>9s} "
             f"{'worst %':>8s} {'a_i %':>8s} {'bound %':>8s} {'P>lim %':>8s} {'RMS after':>9s}"]
    for r in rows:
        lines.append(f"{r['estimator']:14s} {r['order']:2d} {r['forgetting']:6.3f} {r['tau_ms']:8.2f} "
                     f"{r['tau_err_pct']:+8.1f} {r['J_err_pct']:+9.1f} "
                     f"{max(r['tau_worst_pct'], r['J_worst_pct']):8.1f} {r['a_err_pct']:8.1f} "
                     f"{r['at_bound_pct']:8.1f} {r['trace_over_limit_pct']:8.1f} {r['rms_after']:9.2f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    from common.helpformat import HelpFormatter

    ap = argparse.ArgumentParser(prog="python -m studies.estimator_study", formatter_class=HelpFormatter,
                                 description=__doc__.split("\n\n")[0] + " Compares the estimators by order, "
                                 "encoder resolution and excitation; writes estimator_study.csv and .png.")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--duration", type=float, default=40.0, help="simulated time of each study case [s]")
    ap.add_argument("--seed", type=int, default=0, help="random seed of the study cases (sub-count start offset, noise)")
    ap.add_argument("--closed-loop", type=float, default=0.0, metavar="SECONDS",
                    help="also run paper-order3 with every estimator for this long (built-in FMU)")
    args = ap.parse_args(argv)
    rows = study(args.out, default_cases(args.duration, args.seed))
    for r in rows:
        print(f"{r['plant']:9s} {r['loop']:8s} {r['excitation']:9s} res={r['resolution']:<5d} "
              f"n={r['order']} {r['estimator']:14s} fr_bias={r['fr_bias']:.3g} "
              f"fr_wander={r['fr_wander']:.3g} coef_bias={r['coef_bias']:.3g} "
              f"coef_wander={r['coef_wander']:.3g} rms={r['rms_before']:.3g}->{r['rms_after']:.3g}")
    ex = exact_plant(seed=args.seed)
    exd = exact_plant(DAMPED_ESTIMATORS, seed=args.seed, plant="section5-damped")
    atomic_write_csv(Path(args.out) / "exact_plant.csv", ex + exd, EXACT_FIELDS)
    print(format_exact(ex))
    print(format_exact(exd))
    if args.closed_loop > 0:
        names = ("rls", "bcls", "iv", "structured", "structured-ls", "structured-iv", "pem", "pem-damped")
        for r in closed_loop(names, args.closed_loop, out_dir=args.out):
            print(f"closed loop {r['estimator']:14s} rms before {r['rms_before']:.2f} after "
                  f"{r['rms_after']:.2f} stable {r['stable']} ({r['status']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
