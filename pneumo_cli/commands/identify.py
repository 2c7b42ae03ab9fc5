"""``pneumo identify``: offline ARMA identification of recorded data (paper section 5).

    pneumo identify DATA.csv --input COL --output COL --order N [--forgetting L]
                   [--lattice NMAX] [--window covariance|prewindowed] [--json]
                   [--plot FILE.png] [--history FILE.csv]

``--lattice NMAX`` reports the performance index J_N (eq. 15) of orders 1..NMAX: the
least-squares cost over the window k = NMAX .. N-1, the same window for every order, nothing
assumed before the first sample (``--window covariance``, the default; exact, equal to batch
least squares on that window). ``--window prewindowed`` sums over k = 0 .. N-1 with zeros assumed
before the first sample (then the first samples' jump from zero dominates J_N of higher orders).
With it each order's J_N is also given over its encoder-noise floor ``n_eq/12 * sum a_i^2`` (the
1-count quantisation error filtered by the order's own A(q^-1)), with the smallest order within
1.2 times its floor: the order the data support (:func:`studies.study.floor_order`).

``--plot FILE.png`` writes the parameter history (Fig. 4) to ``FILE.png`` and the performance index
against order (Fig. 5) to ``FILE_lattice.png`` (lattice up to ``--lattice`` or ``order + 2``).
The parameter history goes to ``--history FILE.csv``, else next to the plot as
``FILE_theta_history.csv``; with neither, ``--json`` includes it inline as ``theta_history``.
``--detrend mean`` (the default) identifies deviations from each column's mean: the ARMA model
of eq. 13 has no constant term, and a recorded angle sits at its operating point (~600 counts),
which an undetrended fit absorbs into the estimates (paper-fig3's data: a2 = 0.04 undetrended,
0.88 detrended). The output says what was removed, and notes when the mean was large against
the signal's spread; ``--detrend none`` keeps the data as they are and notes an offset it left
in (:func:`studies.identify_detrend.detrend`).
Bad input raises ``ValueError`` (exit code 2 through :func:`pneumo_cli.cli.main`).
"""
from __future__ import annotations

import json
import os

import numpy as np

from common.constants import CONTROL_RATE_HZ

_DESCRIPTION = """\
Identify an ARMA model (eq. 13) of order --order from recorded input/output data (paper section 5):
RLS (eq. 16-17) or a quantisation-robust estimator over every row of a CSV file (format:
docs/reference.md; a results.csv of 'pneumo run' is one). The model has no constant term: data
around an operating point (angles near 600 counts) need --detrend mean.

--lattice NMAX also reports the performance index J_N (eq. 15) of orders 1..NMAX over the same
window for every order, each over its encoder-noise floor n_eq/12 * sum a_i^2, and the smallest
order within 1.2 times its floor: the order the data support."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "identify",
        help="identify an ARMA model (eq. 13-17) from a CSV of input/output data",
        description=_DESCRIPTION,
    )
    p.add_argument("data", metavar="DATA.csv", help="CSV file with a header row")
    p.add_argument("--input", required=True, metavar="COL", help="input column [V]")
    p.add_argument("--output", required=True, metavar="COL", help="output column [counts]")
    p.add_argument("--order", required=True, type=int, metavar="N", help="model order n")
    p.add_argument("--forgetting", type=float, default=1.0, metavar="L",
                   help="forgetting factor in (0, 1] (default 1.0)")
    p.add_argument("--lattice", type=int, default=None, metavar="NMAX",
                   help="also report J_N (eq. 15) for orders 1..NMAX: the least-squares cost over "
                        "k = NMAX..N-1, the same window for every order, nothing assumed before the "
                        "first sample (see --window), each over its encoder-noise floor n_eq/12*sum(a_i^2), "
                        "and the smallest order within 1.2 x its floor")
    p.add_argument("--window", choices=["covariance", "prewindowed"], default="covariance",
                   help="J_N window: 'covariance' (default) sums k = NMAX..N-1 over measured "
                        "regressors only; 'prewindowed' sums k = 0..N-1 with zeros assumed before "
                        "the first sample")
    p.add_argument("--detrend", choices=["mean", "none"], default="mean",
                   help="'mean' (default): identify deviations from the mean of each column (the ARMA "
                        "model of eq. 13 has no constant term; recorded angles sit at ~600 counts); "
                        "'none': the data as they are (a note says when they hold a large offset)")
    p.add_argument("--estimator", default="rls",
                   choices=["rls", "robust", "bcls", "iv", "structured", "structured-ls", "structured-iv"],
                   help="parameter estimator: rls (the paper's eq. 16-17, default) or a quantisation-robust one "
                        "(robust = the recommended, the structured section-5 model; see controller/estimators.py)")
    p.add_argument("--reference", metavar="COL", default=None,
                   help="desired-position column [counts]: the instruments of the iv estimators")
    p.add_argument("--rate", type=float, default=CONTROL_RATE_HZ, metavar="HZ", help="sampling rate of the data [Hz]")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="write Fig. 4-like plot to FILE.png and J_N plot to FILE_lattice.png")
    p.add_argument("--history", metavar="FILE.csv", default=None,
                   help="write the parameter history to this CSV")
    p.add_argument("--force", action="store_true", help="overwrite --plot's and --history's files if they exist")
    p.set_defaults(func=run)


def _write_history(path, hist, n) -> None:
    from common.atomic import atomic_output

    header = ",".join(["k"] + [f"a{i + 1}" for i in range(n)] + [f"b{i + 1}" for i in range(n)])
    data = np.column_stack((np.arange(hist.shape[0]), hist))
    with atomic_output(path, suffix=".csv") as tmp:
        np.savetxt(tmp, data, delimiter=",", header=header, comments="", fmt=["%d"] + ["%.17g"] * (2 * n))


def _same_file(a, b) -> bool:
    """``a`` and ``b`` name the same file (``a`` need not exist)."""
    try:
        if os.path.exists(a) and os.path.exists(b):
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def _check_outputs(args) -> None:
    """Every file ``--plot`` and ``--history`` would write: an existing one only with ``--force``."""
    from common.atomic import check_new_file

    if args.history is not None:
        check_new_file(args.history, args.force, "--history")
    if args.plot is not None:
        stem = os.path.splitext(args.plot)[0]
        check_new_file(args.plot, args.force, "--plot")
        check_new_file(stem + "_lattice.png", args.force, "--plot (its J_N plot)")
        if args.history is None:
            check_new_file(stem + "_theta_history.csv", args.force, "--plot (its parameter history)")


def run(args) -> int:
    from controller.identification import identify
    from cosim.identify_io import load_columns, plot_lattice, plot_theta_history
    from studies.identify_detrend import detrend

    if args.order is None or args.order < 1:
        raise ValueError(f"--order must be a positive integer, got {args.order}")
    if args.plot is not None and not args.plot.lower().endswith(".png"):
        raise ValueError(f"--plot must name a .png file, got {args.plot!r}")
    if args.history is not None and _same_file(args.history, args.data):
        raise ValueError(f"--history {args.history!r} is the input data file; it would be overwritten: "
                         "give another file name")
    if args.plot is not None:
        implied = os.path.splitext(args.plot)[0] + "_theta_history.csv"
        if args.history is None and _same_file(implied, args.data):
            raise ValueError(f"--plot {args.plot!r} would write the parameter history to {implied!r}, "
                             "the input data file: give --history or another plot name")
    _check_outputs(args)
    u, y = load_columns(args.data, args.input, args.output)
    (u, y), trend = detrend((u, y), (args.input, args.output), args.detrend)
    nmax = args.lattice
    if nmax is None and args.plot:
        nmax = args.order + 2
    if not (0 < args.rate < float("inf")):
        raise ValueError(f"--rate {args.rate}: give the sampling rate in Hz (> 0)")
    ref = load_columns(args.data, args.input, args.reference)[1] if args.reference else None
    if ref is not None and args.detrend == "mean":
        ref = ref - ref.mean()
    res = identify(u, y, args.order, forgetting=args.forgetting, lattice_nmax=nmax,
                   window=args.window, estimator=args.estimator, Ts=1.0 / args.rate, reference=ref)
    n = res.order
    hist_file = args.history
    if hist_file is None and args.plot:
        hist_file = os.path.splitext(args.plot)[0] + "_theta_history.csv"
    if hist_file:
        _write_history(hist_file, res.theta_history, n)
    if args.plot:
        plot_theta_history(res, args.plot)
        plot_lattice(res, os.path.splitext(args.plot)[0] + "_lattice.png")
    lattice = {str(k): v for k, v in res.lattice_J.items()} if args.lattice else {}
    floor = {}
    if lattice:
        from studies.study import floor_order, floor_ratios

        R = floor_ratios(res.lattice_J, res.lattice_theta, res.lattice_equations)
        floor = {"ratio": {str(m): v for m, v in R.items()},
                 "order": floor_order(res.lattice_J, res.lattice_theta, res.lattice_equations)}
    if args.json:
        doc = {
            "theta": {"a": res.theta_a.tolist(), "b": res.theta_b.tolist()},
            "order": n,
            "forgetting": res.forgetting,
            "n_samples": res.n_samples,
            "lattice_J": lattice,
            "lattice_window": res.lattice_window if lattice else None,
            # J_N over the encoder's quantisation floor n_eq/12*sum(a_i^2) and the order it supports
            "lattice_noise_floor": floor or None,
            "detrend": trend,
        }
        if hist_file:
            doc["theta_history_file"] = os.path.abspath(hist_file)
        else:
            doc["theta_history_file"] = None
            doc["theta_history"] = res.theta_history.tolist()
        print(json.dumps(doc))
        return 0
    print(f"ARMA model order {n}, {res.n_samples} samples, forgetting {res.forgetting:g}")
    for note in trend["notes"]:
        print(f"  note: {note}")
    print(f"  {'i':>3}  {'a_i':>15}  {'b_i [counts/V]':>15}")
    for i in range(n):
        print(f"  {i + 1:>3}  {res.theta_a[i]:>15.8g}  {res.theta_b[i]:>15.8g}")
    if lattice:
        print(f"  lattice J_N by order ({res.lattice_window} window, k = "
              f"{nmax if res.lattice_window == 'covariance' else 0}..{res.n_samples - 1}):")
        R = floor["ratio"]
        print(f"  {'m':>3}  {'J_N':>15}  {'J_N / floor':>12}   (floor: n_eq/12 * sum a_i^2, the 1-count encoder's noise)")
        for k, v in lattice.items():
            r = f"{R[k]:12.3g}" if k in R else f"{'-':>12}"
            print(f"  {k:>3}  {v:>15.8g}  {r}")
        o = floor["order"]
        print(f"  order supported by the data (J_N within 1.2 x its noise floor): {o if o is not None else 'none'}")
    if hist_file:
        print(f"  parameter history: {hist_file}")
    if args.plot:
        print(f"  plots: {args.plot}, {os.path.splitext(args.plot)[0]}_lattice.png")
    return 0
