"""FMU trajectories against the CasADi reference (models.simulate.simulate), see fmu_fixtures."""
from __future__ import annotations

import pytest

from fmu.loader import FmuPlant
from fmu_fixtures import CASES, TOL, model, reference, relative_errors, run_plant

# Model Exchange goes through CVODE with Python callbacks (~0.3 ms per step): one full 2 s case and
# short versions of the others.
ME_CASES = [CASES[0]] + [c[:2] + (0.25,) for c in CASES[1:]]


def _check(path, case):
    beta, kind, duration = case
    t, u, Yref = reference(beta, kind, duration)
    names = model().output_names
    with FmuPlant.open(path) as plant:
        Y = run_plant(plant, beta, t, u, names)
    if duration < 2.0:  # reuse the 2 s reference's prefix when there is one
        Yref = Yref[: len(u)]
    err = relative_errors(Y, Yref, names)
    worst = max(err, key=err.get)
    assert err[worst] <= TOL, f"{path.name} {case}: {worst} relative error {err[worst]:.2e} > {TOL:g} ({err})"
    return err


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[0]}-{c[1]}-{c[2]}s")
def test_cs2_matches_reference(fmu_cs2, case):
    _check(fmu_cs2, case)


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c[0]}-{c[1]}-{c[2]}s")
def test_cs3_matches_reference(fmu_cs3, case):
    _check(fmu_cs3, case)


@pytest.mark.parametrize("case", ME_CASES, ids=lambda c: f"{c[0]}-{c[1]}-{c[2]}s")
def test_me3_matches_reference(fmu_me3, case):
    if case[2] < 2.0:
        # short ME cases: a reference of the same length
        beta, kind, duration = case
        t, u, Yref = reference(beta, kind, duration)
        names = model().output_names
        with FmuPlant.open(fmu_me3) as plant:
            Y = run_plant(plant, beta, t, u, names)
        err = relative_errors(Y, Yref, names)
        worst = max(err, key=err.get)
        assert err[worst] <= TOL, f"ME {case}: {worst} relative error {err[worst]:.2e} ({err})"
    else:
        _check(fmu_me3, case)
