"""What running the plant in a child process costs (issue 21, :mod:`cosim.isolation`).

Prints, from the same session, the wall time of ``run_to_dir`` of one scenario with the plant in
this process (``isolate = "never"``, the baseline) and in a child process (``"always"``), best and
median of REPS runs each, and their ratio and difference: the difference is the child's start-up
(a fresh interpreter importing the master) and the copying of the recorded rows.

Scenarios: the C test plant ``crashy`` (healthy, ``crash_mode = 0``; compiled by tests/c_fmus.py
into a temporary folder) for 10 s, and the built-in plant paper-fig7 (20 s).

Run: .venv/bin/python bench/bench_isolation.py     (prints figures; asserts nothing)
"""
from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]
REPS = 5


def _time(sc, isolate: str) -> list[float]:
    from cosim.runner import run_to_dir

    times = []
    for _ in range(REPS):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            run_to_dir(sc, Path(d) / "o", isolate=isolate, plots=False)
            times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    from c_fmus import build_test_fmu
    from cosim.scenario import load_scenario, scenario_from_dict

    fmu = build_test_fmu("crashy", 2, Path(tempfile.gettempdir()) / "pneumo_bench_c_fmus", ("cs",))
    crashy = scenario_from_dict({
        "name": "crashy", "duration": 10.0,
        "plant": {"kind": "fmu", "fmu": str(fmu), "parameters": {"crash_mode": 0},
                  "mapping": {"input": "u", "input_kind": "command", "beta": "beta", "dp": "", "p_a": "", "p_b": ""}},
        "reference": {"nominal": 0.0}, "controller": {"kind": "lead", "lead": {"K": 0.01, "z0": 0.9, "p0": 0.5}},
        "outputs": {"plots": False}})
    fig7 = load_scenario("paper-fig7")
    for name, sc in (("crashy 10 s (C test FMU)", crashy), ("paper-fig7 20 s (built-in plant)", fig7)):
        _time(sc, "never")  # warm caches (built FMU, compiled kernels)
        here, child = _time(sc, "never"), _time(sc, "always")
        mh, mc = statistics.median(here), statistics.median(child)
        print(f"{name}: in-process best {min(here):.3f} s median {mh:.3f} s; child best {min(child):.3f} s "
              f"median {mc:.3f} s; ratio {mc / mh:.1f}x, difference {mc - mh:+.2f} s")


if __name__ == "__main__":
    main()
