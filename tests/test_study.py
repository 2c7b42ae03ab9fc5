"""The linearisation study along the stroke (studies/study.py) without the lattice runs."""
import json

from studies.study import run_study


def test_study_writes_its_files_and_the_lead_margins(tmp_path):
    s = run_study([200, 600, 1000], tmp_path, lattice=False)
    assert sorted(s["plots"]) == ["bode.png", "poles_zeros.png", "tau.png"]
    for name in ("study.csv", "study.json", "bode.png"):
        assert (tmp_path / name).stat().st_size > 500
    rows = {r["beta_counts"]: r for r in json.loads((tmp_path / "study.json").read_text())["rows"]}
    # the fixed lead (designed for 45 deg on the reduced model at midstroke) keeps the full plant
    # stable with margin along the stroke: the full plant has more phase than eq. 18 near 2 Hz
    for r in rows.values():
        assert 30.0 < r["lead_phase_margin_deg"] < 90.0
        assert r["lead_gain_margin_dB"] > 6.0
        assert 1.0 < r["lead_crossover_hz"] < 2.5
    # tau shortens towards the end of the stroke (eq. 10: tau ~ s (1 - s))
    assert rows[200]["tau_s"] < rows[600]["tau_s"]


def _quantised_arx(n_samples=300, seed=3):
    """An order-2 ARX plant (a double integrator behind a lag, the shape of eq. 18 without its
    third pole) driven by two sines plus noise, read through a truncating 1-count encoder."""
    import numpy as np

    rng = np.random.default_rng(seed)
    a1, a2, b1, b2 = -1.90, 0.905, 4.0, 3.6
    k = np.arange(n_samples)
    u = 2.0 * np.sin(2 * np.pi * 2 * k / 91) + 0.5 * np.sin(2 * np.pi * 17 * k / 91) + 0.2 * rng.standard_normal(k.size)
    y = np.zeros(k.size)
    for i in range(2, k.size):
        y[i] = -a1 * y[i - 1] - a2 * y[i - 2] + b1 * u[i - 1] + b2 * u[i - 2]
    # no mean removal: for this near-integrating plant A(1) y_mean - B(1) u_mean is not 0, and the
    # ARX model has no constant term to absorb it
    return u, np.floor(y)


def test_noise_floor_rule_finds_the_true_order_where_the_relative_rule_overshoots():
    """With the covariance window every extra order keeps fitting the coloured quantisation
    noise A(q) v; the noise-floor rule stops at the order whose J_N reaches n_eq/12 sum a_i^2."""
    from controller import identify
    from studies.study import floor_order, floor_ratios, pick_order

    u, y = _quantised_arx()
    res = identify(u, y, 1, lattice_nmax=6)
    R = floor_ratios(res.lattice_J, res.lattice_theta, res.lattice_equations)
    assert R[1] > 10.0                      # order 1 misses far more than the sensor's noise
    assert 0.7 < R[2] < 1.2                 # order 2 is down to the quantisation floor
    assert floor_order(res.lattice_J, res.lattice_theta, res.lattice_equations) == 2
    assert pick_order(res.lattice_J, 0.1) > 2
    # the floor is the order's own: the estimate of order 2 is close to the plant's
    assert abs(res.lattice_theta[2][0] + 1.90) < 0.05 and abs(res.lattice_theta[2][1] - 0.905) < 0.05


def test_lattice_theta_is_the_batch_least_squares_over_the_window():
    import numpy as np

    from controller import identify

    u, y = _quantised_arx()
    n_max = 4
    res = identify(u, y, 1, lattice_nmax=n_max)
    assert res.lattice_equations == len(y) - n_max
    for m in (1, 2, 3):
        rows = range(n_max, len(y))
        Phi = np.array([[-y[k - i] for i in range(1, m + 1)] + [u[k - i] for i in range(1, m + 1)] for k in rows])
        th = np.linalg.lstsq(Phi, y[n_max:], rcond=None)[0]
        assert np.allclose(res.lattice_theta[m], th, rtol=1e-7, atol=1e-9)
        assert np.isclose(res.lattice_J[m], float(np.sum((y[n_max:] - Phi @ th) ** 2)), rtol=1e-8)


def test_floor_order_is_none_when_no_order_reaches_the_floor():
    from studies.study import floor_order

    J = {1: 1000.0, 2: 500.0}
    theta = {1: [-0.9, 1.0], 2: [-1.9, 0.9, 1.0, 1.0]}
    assert floor_order(J, theta, n_eq=100) is None


def test_study_cli_prints_each_orders_margin_to_its_noise_floor(tmp_path, capsys):
    """The order rule's margin per order (J_N over its floor) is printed beside the order picked,
    and the order is the smallest whose margin is within the floor ratio."""
    from pneumo_cli.cli import main

    assert main(["study", "linearise", "--from", "600", "--to", "650", "--step", "50", "--out", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    head = next(x for x in lines if x.split()[:1] == ["beta"])
    cols = head.split("(")[0].split()
    assert "order" in cols and cols[cols.index("rule") + 1:] == ["R1", "R2", "R3", "R4", "R5", "R6"]
    rows = [x.split() for x in lines if x.split()[:1] in (["600"], ["650"])]
    assert len(rows) == 2
    for r in rows:
        R = [float(v) for v in r[5:11]]
        order = int(r[3])
        assert R[order - 1] <= 1.2 and all(x > 1.2 for x in R[:order - 1])
