"""Sweeps: one scenario run over a grid or a seeded random sample of its settings.

A sweep file (TOML)::

    scenario = "paper-fig7"          # built-in name or scenario file (relative to this file)
    [base]                           # optional overrides applied to every case (dotted keys)
    duration = 8.0
    [grid]                           # Cartesian product
    "reference.nominal" = [300, 600, 900]
    "controller.forgetting" = [0.95, 0.98]
    [random]                         # and/or a seeded random sample
    n = 20
    seed = 1
    [random.params]
    "plant.parameters.kp" = { low = 1.0e-5, high = 2.0e-5 }
    "controller.order" = { choices = [2, 3] }
    [outputs]
    case_results = false             # also keep each case's results.csv and summary.json

Keys are dotted paths into the scenario (``plant.parameters.<name>`` for plant parameters).

Execution goes through ``dask.distributed`` in both cases: a ``LocalCluster`` of worker processes
by default, or the cluster at ``--scheduler ADDRESS``, so a laptop study moves to a cluster
unchanged. Cases are independent tasks; only scenario dicts and paths cross the wire (FMU handles
are not picklable): each worker process builds/extracts the FMU once and reuses the instance.

Every finished case writes ``cases/<id>.json`` atomically; a re-run into the same folder skips the
cases whose file exists (resume). A case that raises is recorded with its error and does not stop
the others. The table of all cases is written as ``sweep.csv`` and ``sweep.parquet``.
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import time
import traceback
from pathlib import Path

import numpy as np

from models.atomic import atomic_write_bytes, atomic_write_json
from models.tomlfile import read_toml

METRICS = ["status", "stable", "rms_error_before_counts", "rms_error_after_counts", "steady_offset_counts",
           "peak_dp_Pa", "wall_time_s", "real_time_factor", "fault_time_s", "message"]


class SweepError(ValueError):
    """A sweep file is invalid; the message names the key."""


# ---------------------------------------------------------------------------------- sweep file
def load_sweep(path) -> dict:
    path = Path(path)
    doc = read_toml(path, SweepError, "sweep file")
    return parse_sweep(doc, origin=str(path), base_dir=path.parent)


def parse_sweep(doc: dict, origin: str = "sweep", base_dir: Path | None = None) -> dict:
    """Validate a sweep document; returns ``{"scenario": dict, "cases": [overrides...], ...}``."""
    from .scenario import SCENARIO_DIR, ScenarioError, scenario_from_dict

    allowed = {"scenario", "base", "grid", "random", "outputs"}
    bad = set(doc) - allowed
    if bad:
        raise SweepError(f"{origin}: unknown key(s) {sorted(bad)}; allowed: {sorted(allowed)}")
    if "scenario" not in doc:
        raise SweepError(f"{origin}: scenario: give a built-in name or a scenario file")
    ref = doc["scenario"]
    if isinstance(ref, dict):
        base_doc = copy.deepcopy(ref)
    elif isinstance(ref, str):
        p = Path(ref)
        if not p.suffix and (SCENARIO_DIR / f"{ref}.toml").exists():
            p = SCENARIO_DIR / f"{ref}.toml"
        elif base_dir is not None and not p.is_absolute():
            p = base_dir / p
        if not p.exists():
            raise SweepError(f"{origin}: scenario: '{ref}' is neither a built-in scenario nor a file")
        base_doc = read_toml(p, SweepError, f"{origin}: scenario file")
        fmu = base_doc.get("plant", {}).get("fmu")
        if fmu and not Path(fmu).is_absolute():
            base_doc["plant"]["fmu"] = str((p.parent / fmu).resolve())
    else:
        raise SweepError(f"{origin}: scenario: must be a name, a path or a table")
    for key, value in (doc.get("base") or {}).items():
        _set_path(base_doc, key, value, f"{origin}: base.{key}")

    cases = []
    grid = doc.get("grid") or {}
    if not isinstance(grid, dict):
        raise SweepError(f"{origin}: grid: must be a table of dotted key = [values]")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SweepError(f"{origin}: grid.{key}: must be a non-empty list of values")
    if grid:
        keys = list(grid)
        for combo in itertools.product(*(grid[k] for k in keys)):
            cases.append(dict(zip(keys, combo)))
    rnd = doc.get("random")
    if rnd:
        bad = set(rnd) - {"n", "seed", "params"}
        if bad:
            raise SweepError(f"{origin}: random: unknown key(s) {sorted(bad)}; allowed: n, seed, params")
        n = rnd.get("n")
        if not isinstance(n, int) or n < 1:
            raise SweepError(f"{origin}: random.n: must be a positive integer")
        rng = np.random.default_rng(rnd.get("seed", 0))
        spec = rnd.get("params") or {}
        if not spec:
            raise SweepError(f"{origin}: random.params: give at least one parameter to sample")
        samples = []
        for i in range(n):
            s = {}
            for key, dist in spec.items():
                s[key] = _draw(rng, dist, f"{origin}: random.params.{key}")
            samples.append(s)
        cases = [dict(c, **s) for c in (cases or [{}]) for s in samples]
    if not cases:
        cases = [{}]
    out = doc.get("outputs") or {}
    bad = set(out) - {"case_results"}
    if bad:
        raise SweepError(f"{origin}: outputs: unknown key(s) {sorted(bad)}; allowed: case_results")

    # validate every case now: errors name the key before anything runs
    for c in cases:
        d = apply_overrides(base_doc, c, origin)
        try:
            scenario_from_dict(d, origin=f"{origin} (case {c})")
        except ScenarioError as exc:
            raise SweepError(str(exc)) from None
    return {"scenario": base_doc, "cases": cases, "case_results": bool(out.get("case_results", False))}


def _draw(rng, dist, where):
    if not isinstance(dist, dict):
        raise SweepError(f"{where}: must be a table {{low, high}} or {{choices}}")
    if "choices" in dist:
        ch = dist["choices"]
        if not isinstance(ch, list) or not ch:
            raise SweepError(f"{where}.choices: must be a non-empty list")
        return ch[int(rng.integers(len(ch)))]
    if {"low", "high"} <= set(dist):
        lo, hi = dist["low"], dist["high"]
        if not (isinstance(lo, (int, float)) and isinstance(hi, (int, float)) and lo <= hi):
            raise SweepError(f"{where}: need numbers low <= high")
        if dist.get("log"):
            return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        return float(rng.uniform(lo, hi))
    raise SweepError(f"{where}: give low and high (uniform, optional log = true) or choices")


def _set_path(doc: dict, key: str, value, where: str) -> None:
    parts = key.split(".")
    d = doc
    for p in parts[:-1]:
        nxt = d.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise SweepError(f"{where}: '{p}' is not a table")
        d = nxt
    d[parts[-1]] = value


def apply_overrides(base: dict, overrides: dict, origin: str = "sweep") -> dict:
    d = copy.deepcopy(base)
    for key, value in overrides.items():
        _set_path(d, key, value, f"{origin}: {key}")
    return d


def case_id(index: int, overrides: dict) -> str:
    h = hashlib.sha1(json.dumps(overrides, sort_keys=True, default=str).encode()).hexdigest()[:8]
    return f"{index:05d}-{h}"


# ---------------------------------------------------------------------------------- one case
_PLANTS: dict = {}  # per worker process: FMU path -> opened plant, reused across cases


def run_case(scenario_doc: dict, overrides: dict, cid: str, out_dir: str, case_results: bool) -> dict:
    """Run one case in a worker; never raises: errors become a row with ``status = "error"``."""
    from .master import Master
    from .runner import offline_analysis
    from .scenario import scenario_from_dict
    from .summary import compute_summary

    t0 = time.perf_counter()
    row = {"case": cid, **{f"param:{k}": v for k, v in overrides.items()}, "started_at": time.time()}
    try:
        doc = apply_overrides(scenario_doc, overrides)
        sc = scenario_from_dict(doc, origin=f"case {cid}")
        sc.name = f"{sc.name}-{cid}"
        result = Master(sc, plant_cache=_PLANTS).setup().run()
        result.offline = offline_analysis(result)
        summary = compute_summary(result)
        if case_results:
            cdir = Path(out_dir) / "cases" / cid
            result.recorder.write_csv(cdir / "results.csv")
            atomic_write_json(cdir / "summary.json", summary)
        row.update({k: summary.get(k) for k in METRICS})
        lat = summary.get("offline", {}).get("lattice_J")
        if lat:
            row.update({f"lattice_J{k}": v for k, v in lat.items()})
        th = summary.get("final_theta") or {}
        for i, v in enumerate(th.get("a", [])):
            row[f"theta_a{i+1}"] = v
        for i, v in enumerate(th.get("b", [])):
            row[f"theta_b{i+1}"] = v
    except Exception as exc:  # noqa: BLE001 - a failed case is data, not a crash
        row.update({"status": "error", "stable": False, "message": f"{type(exc).__name__}: {exc}",
                    "traceback": traceback.format_exc(limit=5)})
    row["case_wall_s"] = time.perf_counter() - t0
    row["finished_at"] = time.time()
    atomic_write_json(Path(out_dir) / "cases" / f"{cid}.json", row)
    return row


# ---------------------------------------------------------------------------------- the sweep
def run_sweep(sweep: dict, out_dir, workers: int | None = None, scheduler: str | None = None,
              progress: bool = True) -> dict:
    """Run every case not already finished in ``out_dir``; returns counts and the table paths."""
    from dask.distributed import Client, LocalCluster, as_completed

    out = Path(out_dir)
    (out / "cases").mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "sweep.json", {"scenario": sweep["scenario"], "cases": sweep["cases"]})
    todo = []
    for i, ov in enumerate(sweep["cases"]):
        cid = case_id(i, ov)
        if not (out / "cases" / f"{cid}.json").exists():
            todo.append((cid, ov))
    n_done_before = len(sweep["cases"]) - len(todo)
    t0 = time.perf_counter()
    failed = 0
    if todo:
        cluster = None
        if scheduler:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(n_workers=workers or 1, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=40)
            client = Client(cluster)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), desc="cases", unit="case")
        try:
            futs = [client.submit(run_case, sweep["scenario"], ov, cid, str(out), sweep["case_results"],
                                  key=f"case-{cid}", pure=False) for cid, ov in todo]
            for fut in as_completed(futs):
                row = fut.result()
                failed += row.get("status") != "ok"
                if bar is not None:
                    bar.set_postfix(failed=failed)
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
            client.close()
            if cluster is not None:
                cluster.close()
    wall = time.perf_counter() - t0
    table = write_table(out, sweep)
    return {"cases": len(sweep["cases"]), "ran": len(todo), "skipped": n_done_before,
            "failed": int(table["status"].ne("ok").sum()) if len(table) else 0,
            "wall_s": wall, "csv": str(out / "sweep.csv"), "parquet": str(out / "sweep.parquet")}


def write_table(out: Path, sweep: dict):
    """Assemble ``sweep.csv`` and ``sweep.parquet`` from the case files, in case order."""
    import io

    import pandas as pd

    rows = []
    for i, ov in enumerate(sweep["cases"]):
        f = out / "cases" / f"{case_id(i, ov)}.json"
        if f.exists():
            r = json.loads(f.read_text())
            r.pop("traceback", None)
            rows.append(r)
    df = pd.DataFrame(rows)
    buf = io.StringIO()
    df.to_csv(buf, index=False)
    atomic_write_bytes(out / "sweep.csv", buf.getvalue().encode())
    pbuf = io.BytesIO()
    df.to_parquet(pbuf, index=False)
    atomic_write_bytes(out / "sweep.parquet", pbuf.getvalue())
    return df


def plot_table(table_path, x: str, metric: str, out, y: str | None = None) -> None:
    """A metric against one swept parameter (lines) or two (a colour map)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from models.atomic import save_figure

    p = Path(table_path)
    if not p.exists():
        raise SweepError(f"sweep table '{p}' does not exist (run 'pneumo sweep' first)")
    df = pd.read_parquet(p) if p.suffix == ".parquet" else pd.read_csv(p)
    cols = list(df.columns)

    def col(name):
        for c in (name, f"param:{name}"):
            if c in cols:
                return c
        raise SweepError(f"column '{name}' is not in {p.name}; available: {', '.join(cols)}")

    cx, cm = col(x), col(metric)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ok = df[df["status"] == "ok"] if "status" in cols else df
    if y is None:
        d = ok.groupby(cx)[cm].mean().sort_index()
        ax.plot(d.index, d.values, "o-")
        ax.set_ylabel(metric)
    else:
        cy = col(y)
        piv = ok.pivot_table(index=cy, columns=cx, values=cm, aggfunc="mean")
        im = ax.pcolormesh(piv.columns.astype(float), piv.index.astype(float), piv.values, shading="nearest")
        fig.colorbar(im, ax=ax, label=metric)
        ax.set_ylabel(y)
    ax.set_xlabel(x)
    ax.grid(True, alpha=0.4)
    ax.set_title(f"{metric} ({len(ok)} cases)")
    save_figure(fig, out)
    plt.close(fig)
