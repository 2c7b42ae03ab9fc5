"""Cost of one fine step of the built-in CS FMU (FMI 2.0) on paper-fig7's fine loop.

A small C driver replays the master's fine loop of paper-fig7 on the FMU binary: 1820 controller
periods of 100 fine steps (h = 1/9100 s), each with fmi2SetReal of the valve voltage
v = kp (dp_cmd - dp) (saturated at +-10 V), fmi2DoStep and fmi2GetReal of beta, dp, p_a, p_b, with
the command dp_cmd of each period from a paper-fig7 results.csv (the final beta is that run's to
the last bit). Prints

* instructions per fine step (valgrind --tool=callgrind, when installed; the driver's own loop,
  some 35 instructions a step, included),
* the CPU time of the 20 s and, with ``--against OTHER.fmu`` (e.g. one built by another checkout),
  the ratio of the two, timed alternately in one process (best of ``--repeat``), with both final
  betas (equal when the two give the same numbers).

Asserts nothing. Run: .venv/bin/python bench/bench_fine_step.py [--against main.fmu] [--callgrind]
"""
from __future__ import annotations

import argparse
import csv
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

_DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
typedef void *(*inst_t)(const char *, int, const char *, const char *, const void *, int, int);
typedef int (*setup_t)(void *, int, double, double, int, double);
typedef int (*f0_t)(void *);
typedef void (*free_t)(void *);
typedef int (*set_t)(void *, const unsigned *, size_t, const double *);
typedef int (*get_t)(void *, const unsigned *, size_t, double *);
typedef int (*step_t)(void *, double, double, int);
static void logger(void *e, const char *n, int s, const char *c, const char *m, ...) {
    (void)e; (void)s; (void)c; fprintf(stderr, "%s: %s\n", n, m);
}
static void *alloc(size_t n, size_t s) { return calloc(n, s); }
static double *cmd;
static int nper;
/* the fine loop of paper-fig7 on one FMU binary; CPU seconds, the final beta in *beta */
static double run(const char *so, const char *guid, double *beta) {
    void *h = dlopen(so, RTLD_NOW | RTLD_LOCAL), *in;
    struct { void *l, *a, *f, *s, *e; } cb = {(void *)logger, (void *)alloc, (void *)free, 0, 0};
    unsigned uvr = 1, yvr[4] = {100, 109, 102, 103};   /* u_valve; beta, dp, p_a, p_b */
    double y[4], t = 0.0, H = 1.0 / 9100.0, kp = KP;
    struct timespec a, b;
    set_t set; get_t get; step_t step;
    if (!h) { fprintf(stderr, "%s\n", dlerror()); exit(2); }
    in = ((inst_t)dlsym(h, "fmi2Instantiate"))("bench", 1, guid, "", &cb, 0, 0);
    if (!in) exit(3);
    ((setup_t)dlsym(h, "fmi2SetupExperiment"))(in, 0, 0.0, 0.0, 0, 0.0);
    ((f0_t)dlsym(h, "fmi2EnterInitializationMode"))(in);
    ((f0_t)dlsym(h, "fmi2ExitInitializationMode"))(in);
    set = (set_t)dlsym(h, "fmi2SetReal"); get = (get_t)dlsym(h, "fmi2GetReal"); step = (step_t)dlsym(h, "fmi2DoStep");
    get(in, yvr, 4, y);
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &a);
    for (int j = 0; j < nper; ++j)
        for (int k = 0; k < 100; ++k) {
            double v = kp * (cmd[j] - y[1]);
            if (v > 10.0) v = 10.0; else if (v < -10.0) v = -10.0;
            set(in, &uvr, 1, &v);
            if (step(in, t, H, 1) > 1) { fprintf(stderr, "doStep failed at t = %g\n", t); exit(4); }
            get(in, yvr, 4, y);
            t += H;
        }
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &b);
    *beta = y[0];
    ((free_t)dlsym(h, "fmi2FreeInstance"))(in);
    return (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
}
/* driver CMDFILE NPER REPEAT SO GUID [SO GUID]: best CPU time of each, alternately */
int main(int argc, char **argv) {
    FILE *f = fopen(argv[1], "rb");
    int rep = atoi(argv[3]), nfmu = (argc - 4) / 2;
    double best[2] = {1e30, 1e30}, beta[2];
    nper = atoi(argv[2]);
    cmd = malloc(sizeof(double) * (size_t)nper);
    if (!f || fread(cmd, sizeof(double), (size_t)nper, f) != (size_t)nper) return 1;
    fclose(f);
    for (int r = 0; r < rep; ++r)
        for (int i = 0; i < nfmu; ++i) {
            double s = run(argv[4 + 2 * i], argv[5 + 2 * i], &beta[i]);
            if (s < best[i]) best[i] = s;
        }
    for (int i = 0; i < nfmu; ++i) printf("%.9g %.17g\n", best[i], beta[i]);
    return 0;
}
"""


def _commands(results_csv: Path) -> list[float]:
    with open(results_csv, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [float(r["dp_cmd_Pa"]) for r in rows[:-1]]   # the last row is t = 20 s: no period follows


def _unpack(fmu: Path, into: Path) -> tuple[Path, str]:
    """The FMI 2 binary of ``fmu`` and its GUID."""
    with zipfile.ZipFile(fmu) as zf:
        md = zf.read("modelDescription.xml").decode()
        so = next(n for n in zf.namelist() if n.startswith("binaries/") and n.endswith((".so", ".dylib")))
        out = into / f"{fmu.stem}_{len(list(into.iterdir()))}{Path(so).suffix}"
        out.write_bytes(zf.read(so))
    guid = re.search(r'guid="([^"]+)"', md)
    if guid is None:
        raise SystemExit(f"{fmu}: not an FMI 2.0 FMU (no guid in its modelDescription.xml)")
    return out, guid.group(1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--against", type=Path, help="another CS2 plant FMU to time in the same process")
    ap.add_argument("--results", type=Path, help="a paper-fig7 results.csv (default: run paper-fig7)")
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--callgrind", action="store_true", help="count instructions (valgrind)")
    args = ap.parse_args()

    from fmu.build import build_fmu
    from models.parameters import ParameterSet

    kp = ParameterSet.paper()["kp"]
    with tempfile.TemporaryDirectory(prefix="pneumo_fine_step_") as tmp:
        d = Path(tmp)
        results = args.results
        if results is None:
            subprocess.run([sys.executable, "-m", "pneumo_cli.cli", "run", "paper-fig7", "--out", str(d / "run")],
                           check=True, capture_output=True)
            results = d / "run" / "results.csv"
        cmds = _commands(results)
        (d / "cmd.bin").write_bytes(struct.pack(f"{len(cmds)}d", *cmds))
        (d / "driver.c").write_text(_DRIVER)
        cc = os.environ.get("CC", "gcc")
        subprocess.run([cc, "-std=c99", "-O2", f"-DKP={kp!r}", "-o", str(d / "driver"), str(d / "driver.c"), "-ldl"],
                       check=True)
        fmus = [build_fmu(2, "cs")] + ([args.against] if args.against else [])
        libs = [_unpack(Path(f), d) for f in fmus]
        n_fine = 100 * len(cmds)
        argv = [str(d / "driver"), str(d / "cmd.bin"), str(len(cmds)), str(args.repeat)]
        out = subprocess.run(argv + [x for so, g in libs for x in (str(so), g)], check=True, capture_output=True,
                             text=True).stdout.split("\n")
        times = [(float(line.split()[0]), line.split()[1]) for line in out if line.strip()]
        print(f"paper-fig7's fine loop, {n_fine} fine steps; CPU time, best of {args.repeat}:")
        for f, (sec, beta) in zip(fmus, times):
            print(f"  {sec:.4f} s ({1e6 * sec / n_fine:.3f} us a fine step), final beta {beta} rad: {f}")
        if args.against:
            print(f"  this checkout / --against = {times[0][0] / times[1][0]:.3f}; final betas "
                  f"{'equal' if times[0][1] == times[1][1] else 'DIFFER'}")
        if args.callgrind:
            if shutil.which("valgrind") is None:
                print("valgrind is not installed: no instruction counts")
                return
            for f, (so, g) in zip(fmus, libs):
                res = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={d / 'cg.out'}",
                                      *argv[:3], "1", str(so), g], capture_output=True, text=True)
                m = re.search(r"Collected : (\d+)", res.stderr)
                print(f"  {int(m.group(1)) / n_fine:.1f} instructions a fine step (callgrind, with the driver's "
                      f"loop): {f}" if m else f"  callgrind failed: {res.stderr[-300:]}")


if __name__ == "__main__":
    main()
