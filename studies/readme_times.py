"""The README's command times, measured by running the README (issue 23).

``tests/test_readme.py`` runs every shell and Python block of README.md top to bottom and times
each command into a JSON record (``{"machine": {...}, "total_seconds": ..., "commands":
[{"command", "seconds"}, ...]}``; ``PNEUMO_README_TIMES=FILE`` copies it to ``FILE``). This module
writes the README paragraph between ``<!-- measured:times -->`` and ``<!-- /measured:times -->``
from such a record and checks a README's stated times against a fresh one::

    PNEUMO_README_TIMES=/tmp/t.json python -m pytest -q tests/test_readme.py
    python -m studies.readme_times /tmp/t.json --write README.md
    python -m studies.readme_times /tmp/t.json --check README.md     # exit 1 outside 0.2x-5x

Machines differ by 4-5x, so the check is of the order of magnitude only (:data:`LOW`,
:data:`HIGH`); times under :data:`FLOOR` seconds on both sides always agree (start-up noise).
"""
from __future__ import annotations

import argparse
import re
import sys
import textwrap
from pathlib import Path

from .readme_numbers import _block, update

KEY = "times"
#: a stated time agrees when fresh / stated is within [LOW, HIGH]
LOW, HIGH = 0.2, 5.0
#: seconds below which two times always agree
FLOOR = 3.0
#: commands listed one by one when they take at least this long (s)
LIST_FROM = 3.0


def label(command: str) -> str:
    """``pneumo study linearise`` for ``pneumo study linearise --from 100 ...``: the words before
    the first option, redirection or pipe, at most three."""
    words: list[str] = []
    for w in command.split():
        if w.startswith(("-", ">", "|", "<")) or len(words) == 3:
            break
        words.append(w)
    return " ".join(words)


def per_label(record: dict) -> dict:
    """``{label: (seconds summed, number of commands)}`` in the order of the record."""
    out: dict = {}
    for c in record["commands"]:
        s, n = out.get(label(c["command"]), (0.0, 0))
        out[label(c["command"])] = (s + c["seconds"], n + 1)
    return out


def render(record: dict) -> str:
    """The README paragraph: the machine, the whole list's time and every command of >= LIST_FROM s."""
    m = record["machine"]
    items = [f"`{k}` {s:.0f} s" + (f" ({n} commands)" if n > 1 else "")
             for k, (s, n) in per_label(record).items() if s >= LIST_FROM]
    text = (f"Measured by `tests/test_readme.py` (it runs every command of this README in order, with "
            f"`PNEUMO_QUICK=1`) on a {m['cpu_count']}-core {m['platform']} machine"
            + (f" at load average {m['load_average_1min']:.1f}" if m.get("load_average_1min") is not None else "")
            + ": "
            f"all of them {record['total_seconds']:.0f} s; " + ", ".join(items)
            + f"; each other command under {LIST_FROM:.0f} s.")
    return textwrap.fill(text, 100, break_on_hyphens=False, break_long_words=False)


_ITEM = re.compile(r"`([^`]+)` (\d+(?:\.\d+)?) s")
_TOTAL = re.compile(r"all of them (\d+(?:\.\d+)?) s")


def check(readme_text: str, record: dict) -> list[str]:
    """The README's stated times that disagree with ``record`` (outside LOW-HIGH), one line each;
    a README without the block is a problem too."""
    m = _block(KEY).search(readme_text)
    if not m:
        return [f"README has no block <!-- measured:{KEY} --> ... <!-- /measured:{KEY} -->"]
    para = " ".join(m.group(2).split())
    fresh = {k: s for k, (s, _) in per_label(record).items()}
    pairs = [(k, float(v), fresh.get(k)) for k, v in _ITEM.findall(para)]
    t = _TOTAL.search(para)
    if t:
        pairs.append(("all of them", float(t.group(1)), record["total_seconds"]))
    else:
        return ["the times paragraph states no total ('all of them N s')"]
    bad = []
    for name, stated, got in pairs:
        if got is None:
            bad.append(f"`{name}`: stated {stated:g} s, not run")
        elif not (stated < FLOOR and got < FLOOR) and not LOW <= got / max(stated, 1e-9) <= HIGH:
            bad.append(f"`{name}`: stated {stated:g} s, measured {got:.1f} s")
    return bad


def main(argv=None) -> int:
    import json

    p = argparse.ArgumentParser(prog="python -m studies.readme_times", description=__doc__.split("\n\n")[0])
    p.add_argument("record", help="the JSON record of a tests/test_readme.py run (PNEUMO_README_TIMES=FILE)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--write", metavar="README.md", help="replace the times paragraph of this file")
    g.add_argument("--check", metavar="README.md", help="exit 1 when this file's times disagree (0.2x-5x)")
    a = p.parse_args(argv)
    try:
        record = json.loads(Path(a.record).read_text())
        para = render(record)
    except (OSError, ValueError, KeyError) as exc:
        print(f"{a.record}: not a times record of tests/test_readme.py ({exc})", file=sys.stderr)
        return 2
    if a.write:
        from common.atomic import atomic_write_bytes

        path = Path(a.write)
        atomic_write_bytes(path, update(path.read_text(), {KEY: para}).encode())
        print(f"{path}: times paragraph written")
        return 0
    if a.check:
        bad = check(Path(a.check).read_text(), record)
        print("\n".join(bad) if bad else f"{a.check}: the stated times agree with the run")
        return 1 if bad else 0
    print(f"<!-- measured:{KEY} -->\n{para}\n<!-- /measured:{KEY} -->")
    return 0


if __name__ == "__main__":
    sys.exit(main())
