"""The parameter estimators the adaptive controller can use, by name.

All share :class:`~controller.rls.RLS`'s interface: ``update(phi, y_next[, z]) -> theta``,
``theta``, ``P``, ``trace``, ``prediction_error``, ``reset()``; those with
``reference_lags > 0`` take ``z = [y_d(k), y_d(k-1), ..]`` aligned with ``phi(k)``. Each reports
its health (:mod:`controller.health`): ``at_bound`` (at a bound of its search range; always
``False`` for the unbounded RLS, BCLS, IV) and ``trace_limit`` (the prior's ``trace(P)``).

=================  ====================================================================
``rls``            the paper's RLS, eq. 16-17 (:class:`~controller.rls.RLS`)
``bcls``           bias-compensated LS, known noise variance 1/12 (:mod:`controller.bcls`)
``iv``             recursive closed-loop IV, reference instruments (:mod:`controller.ivls`)
``structured``     section 5's model (J_hat, tau), bias-compensated LS
``structured-ls``  section 5's model, plain LS
``structured-iv``  section 5's model, reference instruments (:mod:`controller.structured`)
``pem``            section 5's model, prediction-error method (:mod:`controller.pem`), compiled
                   (:mod:`controller.pem_kernel`)
``pem-damped``     section 5's model with a viscous term ``a``, prediction-error method
``robust``         the recommended one: ``pem-damped``
=================  ====================================================================
"""
from __future__ import annotations

from .rls import RLS

# the other estimators are imported by make_estimator when asked for: a run of the paper's RLS
# does not import them (~1.5 ms of the command's start-up, issue 24)

__all__ = ["ESTIMATORS", "ROBUST", "make_estimator"]

#: The estimator ``"robust"`` stands for (see the closing note of issue 12 for the study).
ROBUST = "pem-damped"

ESTIMATORS = ("rls", "robust", "bcls", "iv", "structured", "structured-ls", "structured-iv", "pem", "pem-damped")


def make_estimator(name: str, n: int, Ts: float, forgetting: float = 0.98, P0: float = 1e4,
                   theta0=None, **options):
    """Build the estimator ``name`` for order ``n`` at the sampling interval ``Ts`` [s].

    ``options`` go to the estimator's constructor (e.g. ``noise_var``, ``noise_mean``,
    ``instruments``, ``tau0``, ``J0``, ``f_c``). ``P0`` and ``theta0`` are RLS-style settings of
    the 2n-coefficient estimate; ``pem`` / ``pem-damped`` ignore them (their prior is ``tau0``,
    ``J0`` with relative variance 1).
    """
    if name == "robust":
        name = ROBUST
    if name == "rls":
        return RLS(n, forgetting, P0, theta0, **options)
    if name == "bcls":
        from .bcls import BCLS

        return BCLS(n, forgetting, P0, theta0, **options)
    if name == "iv":
        from .ivls import RecursiveIV

        return RecursiveIV(n, forgetting, P0, theta0, **options)
    if name in ("pem", "pem-damped"):
        from .pem_kernel import StructuredPEM

        return StructuredPEM(n, Ts, forgetting, damping=name == "pem-damped", **options)
    if name in ("structured", "structured-ls", "structured-iv"):
        from .structured import StructuredEstimator

        method = {"structured": "bcls", "structured-ls": "ls", "structured-iv": "iv"}[name]
        return StructuredEstimator(n, Ts, forgetting, P0, method=method, **options)
    raise ValueError(f"unknown estimator {name!r}; choose one of {', '.join(ESTIMATORS)}")
