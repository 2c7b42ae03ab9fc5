"""FMPy's parsed model descriptions kept on disk, found by the text of ``modelDescription.xml``.

Every run opens its plant FMU, and FMPy's reader (lxml's import and the parse, ~7 ms CPU for the
built-in plant) gives the same :class:`fmpy.model_description.ModelDescription` each time for the
same XML. The parsed object is kept under ``fmu-descriptions`` of the cache folder
(:mod:`common.cachedir`) as a pickle, keyed by a hash of the XML bytes, the validation flag, FMPy's
version and the Python version; only descriptions that were read without an error are kept.

The cache folder is trusted as it is for the compiled kernels and FMUs it holds (which the
process loads and runs): a pickle is read only from there. A file that does not load is a miss.
"""
from __future__ import annotations

import hashlib
import pickle
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

from common.atomic import atomic_write_bytes
from common.cachedir import cache_subdir, prune

#: bump when what is kept changes
FORMAT = 1
#: most files kept; past it the oldest half is removed
MAX_ENTRIES = 1024


def cache_dir() -> Path:
    """The folder of the kept descriptions: ``fmu-descriptions`` in the cache folder."""
    return cache_subdir("fmu-descriptions")


def _xml_digest(path: Path, validate: bool) -> str | None:
    """Hash of the FMU's ``modelDescription.xml`` and of what else the parse depends on; None when
    the XML cannot be read (the reader then reports the problem)."""
    try:
        with zipfile.ZipFile(path) as zf:
            xml = zf.read("modelDescription.xml")
    except Exception:  # noqa: BLE001 - BadZipFile, KeyError, OSError, zlib.error: the reader's to report
        return None
    import fmpy

    h = hashlib.sha256(f"md={FORMAT};validate={bool(validate)};fmpy={fmpy.__version__};"
                       f"python={sys.version_info[:3]}\0".encode())
    h.update(xml)
    return h.hexdigest()[:32]


def read(path: Path, validate: bool, parse: Callable[[], object]):
    """The model description of the FMU ``path``: kept from an earlier parse of the same XML, else
    ``parse()`` (whose errors propagate, nothing kept) kept for the next time."""
    digest = _xml_digest(path, validate)
    if digest is None:
        return parse()
    file = cache_dir() / f"{digest}.pickle"
    try:
        data = file.read_bytes()
    except OSError:
        data = None
    if data is not None:
        try:
            return pickle.loads(data)
        except Exception:  # noqa: BLE001 - a damaged file or an old class layout: parse again
            pass
    md = parse()
    try:
        blob = pickle.dumps(md, protocol=pickle.HIGHEST_PROTOCOL)
        prune(file.parent, ".pickle", MAX_ENTRIES)
        atomic_write_bytes(file, blob)
    except (OSError, pickle.PicklingError, TypeError, AttributeError):
        pass   # a read-only cache folder only costs the parse again
    return md
