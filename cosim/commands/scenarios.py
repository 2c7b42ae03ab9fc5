"""``pneumo scenarios``: list the built-in scenarios."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=run)


def run(args) -> int:
    import tomllib

    from cosim.scenario import SCENARIO_DIR, builtin_names

    for name in builtin_names():
        with (SCENARIO_DIR / f"{name}.toml").open("rb") as fh:
            doc = tomllib.load(fh)
        print(f"{name:14s} {doc.get('description', '')}")
    return 0
