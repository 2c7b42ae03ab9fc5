"""Reading TOML input files with errors that name the file and say what is wrong."""
from __future__ import annotations

import tomllib
from pathlib import Path


def read_toml(path, error: type[Exception], what: str) -> dict:
    """Parse ``path``; a missing file or bad TOML raises ``error`` naming ``what`` and the path."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise error(f"{what} '{path}' does not exist") from None
    except IsADirectoryError:
        raise error(f"{what} '{path}' is a folder, not a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} '{path}' is not valid TOML: {exc}") from None
