"""Names of signals and systems as python-control addresses them (no '.', units as suffixes)."""
from __future__ import annotations


def signal_name(name: str, unit: str) -> str:
    """``name`` with its unit as a suffix, as the columns of results.csv (``p_a_Pa``; ``rad/s`` ->
    ``rad_per_s``; dimensionless: the bare name): an identifier python-control can address."""
    if unit in ("", "1"):
        return name
    u = unit.replace("^", "").replace(" ", "_")
    u = "per_" + u[2:] if u.startswith("1/") else u.replace("/", "_per_")
    return f"{name}_{u}"


def system_name(text: str) -> str:
    """``text`` as a python-control system name (which may not hold a '.')."""
    return text.replace(".", ",")
