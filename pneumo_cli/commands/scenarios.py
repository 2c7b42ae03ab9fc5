"""``pneumo scenarios``: list the built-in scenarios."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("scenarios", help="list the built-in scenarios",
                       description="List the built-in scenarios with one line each. Run one with 'pneumo run NAME "
                                   "--out DIR'; their TOML files (cosim/scenarios/) are examples to copy, and "
                                   "docs/reference.md lists every key.")
    p.set_defaults(func=run)


def run(args) -> int:
    import tomllib

    from cosim.scenario import SCENARIO_DIR, builtin_names

    for name in builtin_names():
        with (SCENARIO_DIR / f"{name}.toml").open("rb") as fh:
            doc = tomllib.load(fh)
        print(f"{name:14s} {doc.get('description', '')}")
    return 0
