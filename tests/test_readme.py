"""The README as an executable document (issue 23): every ```sh and ```python block of README.md
runs, in order, in one fresh temporary folder, so the README cannot drift from the tool.

* ```toml blocks are data; a ```toml block after ``<!-- file: NAME -->`` is written to ``NAME`` in
  the folder when it is reached (a scenario a later command reads).
* A block after ``<!-- not run: WHY -->`` is skipped (the ``make`` commands, which install).
* ``pneumo`` is a wrapper first on ``PATH`` running ``sys.executable -m pneumo_cli.cli`` with this
  checkout on ``PYTHONPATH`` (works in a worktree and in CI).
* ``PNEUMO_QUICK=1`` is set: the README says it shortens ``study paper`` / ``report`` (the only
  command that takes minutes); every other command runs as written.

Each shell command is timed (a bash DEBUG trap); the durations go to ``readme_times.json`` in the
pytest tmp folder and, with ``PNEUMO_README_TIMES=FILE``, to ``FILE`` too, from which
``python -m studies.readme_times FILE --write README.md`` regenerates the README's
measured command times. The test then checks the README's stated times against this run's within
0.2x-5x (machines differ by 4-5x: only the order of magnitude is checked).
"""
from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

pytestmark = pytest.mark.slow

_FENCE = re.compile(r"^```(\w*)\s*$")
_MARK = re.compile(r"<!--\s*(not run|file)\s*:?\s*([^>]*?)\s*-->")


def readme_blocks(text: str) -> list[dict]:
    """The fenced blocks of ``text`` in order: ``lang``, ``code``, ``line`` (1-based, of the
    fence), ``skip`` (the reason of a ``<!-- not run: ... -->`` marker) and ``file`` (the name of a
    ``<!-- file: NAME -->`` marker), each marker taken from the last non-blank line before the fence."""
    lines = text.splitlines()
    out, i = [], 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m or not m.group(1):
            i += 1
            continue
        j = i - 1
        while j >= 0 and not lines[j].strip():
            j -= 1
        mark = _MARK.search(lines[j]) if j >= 0 else None
        end = i + 1
        while end < len(lines) and not lines[end].startswith("```"):
            end += 1
        out.append({"lang": m.group(1), "line": i + 1, "code": "\n".join(lines[i + 1:end]) + "\n",
                    "skip": mark.group(2) or "not run" if mark and mark.group(1) == "not run" else None,
                    "file": mark.group(2) if mark and mark.group(1) == "file" else None})
        i = end + 1
    return out


def _env(bin_dir: Path) -> dict:
    env = dict(os.environ)
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = f"{ROOT}{os.pathsep}{env['PYTHONPATH']}" if env.get("PYTHONPATH") else str(ROOT)
    env["PNEUMO_QUICK"] = "1"
    env["MPLBACKEND"] = "Agg"
    return env


def _run_sh(code: str, cwd: Path, env: dict, log: Path) -> list[dict]:
    """Run one shell block with ``set -e``; return each command's duration (DEBUG trap timestamps)."""
    stamps = cwd / ".readme-stamps"
    stamps.unlink(missing_ok=True)
    script = (f"set -eo pipefail\ntrap 'printf \"%s\\t%s\\n\" \"$EPOCHREALTIME\" \"$BASH_COMMAND\" >> {stamps}' DEBUG\n"
              f"{code}\ntrue readme-block-end\n")
    with open(log, "a") as fh:
        r = subprocess.run(["bash", "-c", script], cwd=cwd, env=env, stdout=fh, stderr=subprocess.STDOUT)
    rows = [line.split("\t", 1) for line in stamps.read_text().splitlines() if "\t" in line] if stamps.exists() else []
    times = [{"command": c, "seconds": float(b[0]) - float(a[0])} for a, b, c in
             zip(rows, rows[1:], (r_[1] for r_ in rows)) if not c.startswith("true readme-block-end")]
    if r.returncode != 0:
        last = rows[-1][1] if rows else "?"
        pytest.fail(f"README shell command failed (exit {r.returncode}): {last}\n--- log tail ---\n"
                    + "\n".join(log.read_text().splitlines()[-30:]))
    return times


def _run_py(code: str, cwd: Path, env: dict, log: Path, n: int) -> list[dict]:
    script = cwd / f"readme_block_{n}.py"
    script.write_text(code)
    t0 = time.perf_counter()
    with open(log, "a") as fh:
        r = subprocess.run([sys.executable, script.name], cwd=cwd, env=env, stdout=fh, stderr=subprocess.STDOUT)
    if r.returncode != 0:
        pytest.fail(f"README Python block {n} failed (exit {r.returncode})\n--- log tail ---\n"
                    + "\n".join(log.read_text().splitlines()[-30:]))
    return [{"command": f"python block {n}", "seconds": time.perf_counter() - t0}]


def test_readme_blocks_parse():
    """The parser sees the README's blocks and markers: a ``not run`` make block, a file block."""
    blocks = readme_blocks(README.read_text())
    assert blocks and all(b["lang"] for b in blocks)
    assert any(b["skip"] and "make demo" in b["code"] for b in blocks)
    assert any(b["file"] and b["lang"] == "toml" for b in blocks)
    skipped = [b for b in blocks if b["skip"] and b["lang"] in ("sh", "python")]
    assert len(skipped) <= 2, f"keep opt-outs few: {[b['line'] for b in skipped]}"


def test_readme_runs_top_to_bottom(tmp_path, tmp_path_factory):
    """Every shell and Python block of README.md, in order, in an empty folder; exit 0 each."""
    work = tmp_path / "work"
    work.mkdir()
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    wrapper = bin_dir / "pneumo"
    wrapper.write_text(f"#!/bin/sh\nexec {sys.executable} -m pneumo_cli.cli \"$@\"\n")
    wrapper.chmod(0o755)
    env = _env(bin_dir)
    log = tmp_path / "readme.log"
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None   # other jobs slow the run down
    times, n_py, t0 = [], 0, time.perf_counter()
    for b in readme_blocks(README.read_text()):
        if b["skip"]:
            continue
        if b["file"]:
            (work / b["file"]).write_text(b["code"])
        elif b["lang"] == "sh":
            times += _run_sh(b["code"], work, env, log)
        elif b["lang"] == "python":
            n_py += 1
            times += _run_py(b["code"], work, env, log, n_py)
    record = {"machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(),
                          "processor": platform.processor() or platform.machine(),
                          "load_average_1min": load},
              "total_seconds": time.perf_counter() - t0, "commands": times}
    text = json.dumps(record, indent=1)
    (tmp_path_factory.getbasetemp() / "readme_times.json").write_text(text)
    if os.environ.get("PNEUMO_README_TIMES"):
        Path(os.environ["PNEUMO_README_TIMES"]).write_text(text)
    assert n_py >= 1 and len(times) > 20
    from studies.readme_times import check

    problems = check(README.read_text(), record)
    assert not problems, "README times disagree with this run (0.2x-5x): " + "; ".join(problems)


def test_times_check_fails_outside_the_factor():
    """The check can fail: a README generated from one record agrees with it, not with one 10x slower
    or 10x faster (the order of magnitude is what is checked)."""
    from studies import readme_times as rt

    rec = {"machine": {"cpu_count": 2, "platform": "Linux"}, "total_seconds": 120.0,
           "commands": [{"command": "pneumo sweep s.toml --out sw", "seconds": 20.0},
                        {"command": "pneumo scenarios", "seconds": 1.0},
                        {"command": "pneumo study paper --out report", "seconds": 60.0}]}
    text = "x\n<!-- measured:times -->\n<!-- /measured:times -->\n"
    readme = rt.update(text, {rt.KEY: rt.render(rec)})
    assert rt.check(readme, rec) == []
    for f in (10.0, 0.1):
        other = {**rec, "total_seconds": rec["total_seconds"] * f,
                 "commands": [{**c, "seconds": c["seconds"] * f} for c in rec["commands"]]}
        bad = rt.check(readme, other)
        assert any("pneumo sweep" in b for b in bad) and any("all of them" in b for b in bad), bad
    assert rt.check("no block", rec)
