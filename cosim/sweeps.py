"""Sweeps: one scenario run over a grid or a seeded random sample of its settings.

The sweep file (its schema, the cases it expands to, each case's identity) is
:mod:`cosim.sweep_file`; its names are re-exported here (``load_sweep``, ``parse_sweep``,
``SweepError``, ``case_id`` ...). This module runs the cases.

Execution goes through ``dask.distributed`` in both cases: a ``LocalCluster`` of worker processes
by default, or the cluster at ``--scheduler ADDRESS``, so a laptop study moves to a cluster
unchanged. Cases are independent tasks; only scenario dicts and paths cross the wire (FMU handles
are not picklable): each worker process builds/extracts the FMU once and reuses the instance.

Every finished case writes ``cases/<id>.json`` atomically; a re-run into the same folder skips the
cases whose file exists (resume). A case's identity is its full resolved configuration: the
scenario with the case's overrides applied, the content hash of the plant FMU (for the built-in
plant: of the sources it is built from) and of its time tables, and the project version; the id
``<index>-<hash>`` carries it, so a changed scenario, ``[base]``, FMU or version reruns the case,
and the files of cases that no longer belong to the sweep are moved to ``cases/stale/`` (kept,
never mixed into the table). ``retry_failed`` reruns the cases recorded with ``status = "error"``.
A case that raises is recorded with its error and does not stop the others. A case with a
third-party plant FMU or a time limit runs in a child process of its worker
(:mod:`cosim.isolation`): a plant that crashes or hangs is that case's ``fault``, recorded once,
and the worker lives on; a case whose worker died anyway (Dask's ``KilledWorker``) is recorded as
an error. One sweep at a time writes a folder (:func:`cosim.outdir.lock`). The table of all
cases is written as ``sweep.csv`` and ``sweep.parquet``.

Sizes are bounded before anything runs: at most :data:`MAX_CASES` cases (grid product times
``random.n``), at most :data:`MAX_WORKERS` local workers. Ctrl-C stops the sweep, keeps the
finished cases (the table is written) and raises :class:`SweepInterrupted`.
"""
from __future__ import annotations

import json
import logging
import os
import signal
import time
import traceback
from pathlib import Path

from common.atomic import atomic_write_bytes, atomic_write_json, save_figure

from .sweep_file import (MAX_CASES, Distribution, RandomSample, SweepError, SweepFile, SweepOutputs,  # noqa: F401
                         apply_overrides, case_id, case_identity, case_ids, load_sweep, parse_sweep,
                         project_version)

METRICS = ["status", "verdict", "stable", "rms_error_before_counts", "rms_error_after_counts", "steady_offset_counts",
           "peak_dp_Pa", "wall_time_s", "real_time_factor", "fault_time_s", "message"]

#: most local worker processes
MAX_WORKERS = 256


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped the sweep; the finished cases are in :attr:`out` (resume by running again)."""

    def __init__(self, out, done: int, total: int):
        super().__init__(f"{done} of {total} cases done")
        self.out = f"{out} ({done} of {total} cases done; run the same command again to resume)"


# ---------------------------------------------------------------------------------- one case
_PLANTS: dict = {}  # per worker process: FMU path -> opened plant, reused across cases


def run_case(scenario_doc: dict, overrides: dict, cid: str, out_dir: str, case_results: bool,
             timeout: float | None = None) -> dict:
    """Run one case in a worker; never raises: errors become a row with ``status = "error"``.

    A third-party plant FMU, or a time limit (``timeout``, else the scenario's ``timeout``), runs the
    case in a child process (:mod:`cosim.isolation`): a plant that kills its process or hangs is this
    case's ``fault``, recorded once; the worker and the other cases go on."""
    from .isolation import run_master
    from .runner import offline_analysis
    from .scenario import scenario_from_dict
    from .summary import compute_summary

    t0 = time.perf_counter()
    row = {"case": cid, **{f"param:{k}": v for k, v in overrides.items()}, "started_at": time.time()}
    try:
        doc = apply_overrides(scenario_doc, overrides)
        sc = scenario_from_dict(doc, origin=f"case {cid}")
        sc.name = f"{sc.name}-{cid}"
        result = run_master(sc, timeout=timeout, plant_cache=_PLANTS)
        result = result.replace(offline=offline_analysis(result))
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


def _lost_case(out: Path, cid: str, overrides: dict, exc: BaseException) -> dict:
    """The row of a case whose worker process died under it: recorded once, as an error."""
    row = {"case": cid, **{f"param:{k}": v for k, v in overrides.items()}, "status": "error", "stable": False,
           "message": f"the worker process running this case died ({type(exc).__name__}: {exc})",
           "finished_at": time.time()}
    atomic_write_json(out / "cases" / f"{cid}.json", row)
    return row


# ---------------------------------------------------------------------------------- the sweep
def _close_plants() -> int:
    """Close the plants cached in this worker process (removes their extracted FMU folders)."""
    n = 0
    while _PLANTS:
        _, (plant, _touched) = _PLANTS.popitem()
        try:
            plant.close()
        except Exception:  # noqa: BLE001
            pass
        n += 1
    return n


def _read_case(f: Path) -> dict | None:
    try:
        return json.loads(f.read_text())
    except (OSError, ValueError):
        return None  # a damaged case file: the case runs again


def _plan(out: Path, sweep: dict, retry_failed: bool) -> tuple[list, int, int]:
    """Cases to run ``[(id, overrides)]``, cases already done, and stale case files moved aside."""
    cdir = out / "cases"
    ids = case_ids(sweep)
    current = set(ids)
    stale = 0
    for f in sorted(cdir.glob("*.json")):
        if f.stem not in current:
            (cdir / "stale").mkdir(exist_ok=True)
            os.replace(f, cdir / "stale" / f.name)  # another configuration's result: kept, not used
            d = cdir / f.stem
            if d.is_dir():
                os.replace(d, cdir / "stale" / f.stem)
            stale += 1
    todo = []
    for cid, ov in zip(ids, sweep["cases"]):
        f = cdir / f"{cid}.json"
        row = _read_case(f) if f.exists() else None
        if row is None or (retry_failed and row.get("status") == "error"):
            todo.append((cid, ov))
    return todo, len(ids) - len(todo), stale


def _start_local_cluster(workers: int, dashboard: str | None):
    """A LocalCluster whose worker processes never see SIGINT: Ctrl-C reaches this process only,
    which stops the sweep cleanly instead of every worker printing a traceback.

    SIGINT is blocked (not ignored) while the workers start: they inherit the blocked mask, and a
    Ctrl-C during the start-up is delivered here when it ends, so it stops the sweep (the cluster
    just started is closed) instead of being lost."""
    from dask.distributed import LocalCluster

    import dask

    from common import signals

    cluster = None
    if dashboard is not None:
        host, sep, port = dashboard.rpartition(":")
        if not sep or not port.isdigit() or not (0 <= int(port) < 65536) or any(c.isspace() for c in host):
            raise SweepError(f"--dashboard {dashboard!r}: give HOST:PORT or :PORT, e.g. :8787 or 127.0.0.1:8787")
    try:
        with signals.blocked(signal.SIGINT):
            if dashboard is not None:
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=dashboard, silence_logs=logging.ERROR)
            else:
                # dashboard_address=None still starts the scheduler's HTTP server on port 8787 (all
                # interfaces); off means off: no dashboard, no HTTP routes, a loopback port of the OS's choice
                with dask.config.set({"distributed.scheduler.http.routes": []}):
                    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=logging.ERROR,
                                           scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"})
    except KeyboardInterrupt:
        if cluster is not None:
            _quiet_close(cluster)
        raise
    except Exception as exc:  # noqa: BLE001 - distributed wraps everything in RuntimeError
        reason = " ".join(str(exc).split())[:200] or type(exc).__name__
        where = f" with the dashboard at {dashboard!r}" if dashboard is not None else ""
        raise SweepError(f"the local Dask cluster could not start{where}: {reason}") from None
    return cluster


def _connect(Client, scheduler: str):
    """A client of the scheduler at ``scheduler``; what is not a reachable Dask scheduler is a
    one-line error (a service that answers with other bytes made distributed allocate at random)."""
    try:
        return Client(scheduler, timeout="20s")
    except (Exception, MemoryError) as exc:  # noqa: BLE001 - OSError, TimeoutError, protocol garbage
        reason = " ".join(str(exc).split())[:200] or type(exc).__name__
        raise SweepError(f"--scheduler {scheduler}: no Dask scheduler answers there ({reason}); give the address "
                         "a 'dask scheduler' prints, e.g. tcp://HOST:8786") from None


def _quiet_close(obj) -> None:
    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL)
    try:
        obj.close()
    except Exception:  # noqa: BLE001
        pass


def run_sweep(sweep: dict, out_dir, workers: int | None = None, scheduler: str | None = None,
              progress: bool = True, retry_failed: bool = False, dashboard: str | None = None,
              timeout: float | None = None) -> dict:
    """Run every case not already finished in ``out_dir``; returns counts and the table paths.

    ``retry_failed``: also rerun the cases recorded with ``status = "error"``. ``dashboard``: the
    address of the local cluster's Dask dashboard (``None``: no dashboard). ``timeout``: the
    wall-clock limit of each case [s] (default: the scenario's ``timeout``). One sweep at a time
    writes a folder (:func:`cosim.outdir.lock`)."""

    from .outdir import SWEEP_MARKER, check_sweep_dir, lock, mark

    if workers is not None and not (1 <= workers <= MAX_WORKERS):
        raise SweepError(f"workers = {workers}: give 1 to {MAX_WORKERS} local worker processes")
    check_sweep_dir(out_dir)
    with lock(out_dir):
        out = check_sweep_dir(out_dir)
        (out / "cases").mkdir(parents=True, exist_ok=True)
        mark(out, SWEEP_MARKER)
        return _run_sweep(sweep, out, workers, scheduler, progress, retry_failed, dashboard, timeout)


def _run_sweep(sweep, out: Path, workers, scheduler, progress, retry_failed, dashboard, timeout) -> dict:
    from dask.distributed import Client, as_completed

    ids = case_ids(sweep)
    atomic_write_json(out / "sweep.json", {"scenario": sweep["scenario"], "cases": sweep["cases"],
                                           "case_ids": ids, "version": project_version()})
    todo, n_done_before, stale = _plan(out, sweep, retry_failed)
    t0 = time.perf_counter()
    failed = 0
    finished = 0
    if todo:
        cluster = None
        try:
            if scheduler:
                client = _connect(Client, scheduler)
            else:
                cluster = _start_local_cluster(min(workers or 1, len(todo)), dashboard)
                client = Client(cluster)
        except KeyboardInterrupt:
            if cluster is not None:
                _quiet_close(cluster)
            table = write_table(out, sweep)
            raise SweepInterrupted(out, len(table), len(ids)) from None
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), desc="cases", unit="case")
        futs = []
        interrupted = False
        try:
            futs = [client.submit(run_case, sweep["scenario"], ov, cid, str(out), sweep["case_results"], timeout,
                                  key=f"case-{cid}", pure=False) for cid, ov in todo]
            overrides = {f"case-{cid}": (cid, ov) for cid, ov in todo}
            for fut in as_completed(futs):
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - its worker died (KilledWorker) or is gone
                    row = _lost_case(out, *overrides[fut.key], exc)
                finished += 1
                failed += row.get("status") != "ok"
                if bar is not None:
                    bar.set_postfix(failed=failed)
                    bar.update(1)
        except KeyboardInterrupt:
            interrupted = True
            raise
        finally:
            if bar is not None:
                bar.close()
            if interrupted:
                # no pages of tracebacks from tasks and workers cut off on the way down
                for name in ("distributed", "tornado", "asyncio"):
                    logging.getLogger(name).setLevel(logging.CRITICAL)
                try:
                    client.cancel(futs)
                except Exception:  # noqa: BLE001
                    pass
                try:
                    from .isolation import stop_all

                    client.run(stop_all)  # plant children of running cases, and their folders
                except Exception:  # noqa: BLE001 - a worker already gone took its children with it
                    pass
            try:
                client.run(_close_plants)  # extracted FMU folders of the workers' cached plants
            except Exception:  # noqa: BLE001 - a worker already gone has nothing left to close
                pass
            try:
                client.close()
            except Exception:  # noqa: BLE001
                pass
            if cluster is not None:
                try:
                    cluster.close()
                except Exception:  # noqa: BLE001
                    pass
            if interrupted:
                table = write_table(out, sweep)
                raise SweepInterrupted(out, len(table), len(ids)) from None
    wall = time.perf_counter() - t0
    table = write_table(out, sweep)
    return {"cases": len(sweep["cases"]), "ran": len(todo), "skipped": n_done_before, "stale": stale,
            "failed": int(table["status"].ne("ok").sum()) if len(table) else 0,
            "wall_s": wall, "csv": str(out / "sweep.csv"), "parquet": str(out / "sweep.parquet")}


def write_table(out: Path, sweep: dict):
    """Assemble ``sweep.csv`` and ``sweep.parquet`` from the case files, in case order."""
    import io

    import pandas as pd

    rows = []
    for cid in case_ids(sweep):
        f = out / "cases" / f"{cid}.json"
        r = _read_case(f) if f.exists() else None
        if r is not None:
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
    from matplotlib.figure import Figure
    import pandas as pd

    p = Path(table_path)
    if not p.exists():
        raise SweepError(f"sweep table '{p}' does not exist (run 'pneumo sweep' first)")
    if not p.is_file():
        raise SweepError(f"sweep table '{p}' is a folder; give its sweep.parquet or sweep.csv")
    try:
        df = pd.read_parquet(p) if p.suffix == ".parquet" else pd.read_csv(p)
    except Exception as exc:  # noqa: BLE001 - pyarrow/pandas raise many types for a bad file
        detail = ("not UTF-8 text" if isinstance(exc, UnicodeDecodeError)
                  else " ".join(str(exc).split())[:200] or type(exc).__name__)
        raise SweepError(f"sweep table '{p}' cannot be read ({detail}); give the sweep.parquet or sweep.csv "
                         "written by 'pneumo sweep'") from None
    cols = list(df.columns)
    if not cols or not len(df):
        raise SweepError(f"sweep table '{p}' has no rows")

    def col(name):
        for c in (name, f"param:{name}"):
            if c in cols:
                return c
        raise SweepError(f"column '{name}' is not in {p.name}; available: {', '.join(cols)}")

    def numeric(c, what):
        v = pd.to_numeric(df[c], errors="coerce")
        if v.notna().sum() == 0 or (df[c].notna() & v.isna()).any():
            num = [k for k in cols if pd.api.types.is_numeric_dtype(df[k]) and not pd.api.types.is_bool_dtype(df[k])]
            raise SweepError(f"{what} '{c}' is not a numeric column of {p.name}; numeric columns: "
                             f"{', '.join(num) or 'none'}")
        df[c] = v

    cx, cm = col(x), col(metric)
    numeric(cm, "--metric")
    if y is not None:
        numeric(cx, "--x")
        numeric(col(y), "--y")
    fig = Figure(figsize=(6.5, 4.5))
    ax = fig.subplots()
    ok = df[df["status"] == "ok"] if "status" in cols else df
    if not len(ok):
        raise SweepError(f"sweep table '{p}' has no case with status ok to plot")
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
