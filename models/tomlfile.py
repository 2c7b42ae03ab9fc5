"""Reading TOML input files with errors that name the file and say what is wrong."""
from __future__ import annotations

import tomllib
from pathlib import Path

#: larger input files are refused (a scenario, sweep or parameter file is a few kB)
MAX_TOML_BYTES = 10_000_000


def read_toml(path, error: type[Exception], what: str) -> dict:
    """Parse ``path``; a missing, unreadable, non-UTF-8 or bad TOML file raises ``error`` naming
    ``what`` and the path."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_TOML_BYTES + 1)
    except FileNotFoundError:
        raise error(f"{what} '{path}' does not exist") from None
    except IsADirectoryError:
        raise error(f"{what} '{path}' is a folder, not a TOML file") from None
    except OSError as exc:
        raise error(f"{what} '{path}' cannot be read: {exc.strerror or exc}") from None
    if len(data) > MAX_TOML_BYTES:
        raise error(f"{what} '{path}' is larger than {MAX_TOML_BYTES // 1_000_000} MB; is it a TOML file?")
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]  # a UTF-8 byte-order mark (Windows editors): not part of the TOML text
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{what} '{path}' is not UTF-8 text (byte {exc.start}: 0x{data[exc.start]:02x}); "
                    "save it as UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} '{path}' is not valid TOML: {exc}") from None
    except RecursionError:
        raise error(f"{what} '{path}' is not valid TOML: nested too deeply") from None
