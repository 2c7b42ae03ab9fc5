"""FMU archives: safety checks, the model description, the interface to use, extraction.

Everything here looks at files only; nothing loads a binary. Two things spare a run work it did
before (``pneumo run`` opens its plant FMU each time): an archive whose members all passed their
CRC check is not decompressed again for it while it keeps its path, size and modification time
(:func:`common.statmemo.by_stat`), and extraction leaves out ``sources/`` and ``documentation/``,
which the FMI standard provides for building and reading, not for the binary at run time.
"""
from __future__ import annotations

import atexit
import os
import shutil
import stat
import tempfile
import threading
import zipfile
from pathlib import Path, PurePosixPath

from common.statmemo import by_stat

from .errors import CorruptFmuError, FmuUsageError, MissingModelDescriptionError, NoBinaryError, NotAnFmuError, \
    UnsafeArchiveError
from .settings import PLATFORM_DIR, SHARED_LIB_EXT

__all__ = ["check_archive", "read_description", "select_interface", "check_binary", "extract", "PLATFORM", "SO"]

#: binaries/<platform> folder names of this machine in FMI 2 and FMI 3, and the binaries' suffix
#: (FMPy's, defined in fmu.settings)
PLATFORM = PLATFORM_DIR
SO = SHARED_LIB_EXT
KIND_NAME = {"cs": "Co-Simulation", "me": "Model Exchange"}


def unsafe_members(infos) -> list[tuple[str, str]]:
    """``(name, why)`` for every member of a ZIP (``ZipFile.infolist()``) that is unsafe to extract:
    an absolute path or one with ``..`` (``why`` = ``"traversal"``, it would be written outside the
    extraction folder; :func:`check_archive` refuses these) or a symbolic link (``"symlink"``;
    ``zipfile`` extracts it as a plain file holding the link's target, so it is never followed)."""
    out = []
    for info in infos:
        n = info.filename
        pp = PurePosixPath(n.replace("\\", "/"))
        if n.startswith(("/", "\\")) or (len(n) > 1 and n[1] == ":") or ".." in pp.parts:
            out.append((n, "traversal"))
        elif stat.S_ISLNK(info.external_attr >> 16):
            out.append((n, "symlink"))
    return out


def check_archive(path: str | os.PathLike) -> list[str]:
    """Check that ``path`` is a readable, safe FMU archive; return its member names.

    Raises NotAnFmuError, CorruptFmuError, UnsafeArchiveError or MissingModelDescriptionError.
    """
    p = Path(path)
    if not p.exists():
        raise NotAnFmuError(f"FMU file '{p}' does not exist; check the path or build one with 'pneumo build-fmu'")
    if not p.is_file():
        raise NotAnFmuError(f"'{p}' is not a file; pass the path of a .fmu archive")
    if not zipfile.is_zipfile(p):
        raise NotAnFmuError(f"'{p}' is not an FMU: it is not a ZIP archive; pass a .fmu file "
                            "(e.g. one built with 'pneumo build-fmu')")
    try:
        with zipfile.ZipFile(p) as zf:
            infos = zf.infolist()
            bad = _bad_member(p, zf)
    except Exception as exc:  # BadZipFile, zlib.error, EOFError, OSError, ...
        raise CorruptFmuError(f"FMU '{p}' is a corrupt ZIP archive ({exc}); rebuild or re-download it") from None
    if bad is not None:
        raise CorruptFmuError(f"FMU '{p}' is corrupt: member '{bad}' fails its CRC check; rebuild or re-download it")
    for n, why in unsafe_members(infos):
        if why == "traversal":
            raise UnsafeArchiveError(
                f"FMU '{p}' contains the unsafe entry '{n}' (absolute path or '..'), which would be "
                "written outside the extraction directory; refusing to extract it. Rebuild the FMU "
                "with a tool that stores relative paths")
    names = [info.filename for info in infos]
    if "modelDescription.xml" not in names:
        raise MissingModelDescriptionError(
            f"FMU '{p}' has no modelDescription.xml at the archive root; it is not a valid FMU "
            "(rebuild it, and zip the contents of the FMU directory, not the directory itself)")
    return names


class _FailsCrc(Exception):
    """A member of the archive fails its CRC check (its name in ``args[0]``)."""


def _bad_member(path: Path, zf: zipfile.ZipFile) -> str | None:
    """The first member of ``zf`` failing its CRC check (``ZipFile.testzip``), or None; a pass is
    kept while the archive keeps its path, size and modification time (module docstring)."""
    def check() -> str:
        bad = zf.testzip()
        if bad is not None:
            raise _FailsCrc(bad)
        return "ok"

    try:
        by_stat("fmu-crc", "testzip", [Path(os.path.abspath(path))], check)
    except _FailsCrc as exc:
        return str(exc.args[0])
    return None


#: the top folders of an FMU that :func:`extract` leaves out (FMI: for building and for people)
NOT_EXTRACTED = ("sources/", "documentation/")


def read_description(path: Path, validate: bool = True):
    """The fmpy ``ModelDescription`` of ``path``; schema and parse errors as CorruptFmuError.

    A description read before from the same ``modelDescription.xml`` is taken from the cache
    (:mod:`fmu.mdcache`)."""
    from .mdcache import read

    return read(Path(path), validate, lambda: _parse_description(path, validate))


def _parse_description(path, validate: bool):
    from fmpy import read_model_description

    try:
        return read_model_description(str(path), validate=validate)
    except Exception as exc:  # fmpy raises plain Exceptions for schema and parse errors
        lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()]
        detail = "; ".join(lines[:4]) or type(exc).__name__
        if len(lines) > 4:
            detail += f" (and {len(lines) - 4} more)"
        raise CorruptFmuError(
            f"FMU '{path}' has an invalid modelDescription.xml: {detail}"
            + "; fix the FMU or open it with validate=False") from None


def fmi_major(md, path) -> int:
    version = md.fmiVersion
    if version == "2.0":
        return 2
    if version.startswith("3."):
        return 3
    raise CorruptFmuError(f"FMU '{path}' uses FMI {version}; only FMI 2.0 and 3.0 are supported")


def offered(md) -> list[str]:
    """The interfaces an FMU offers: a sublist of ``["cs", "me"]``."""
    return [k for k, iface in (("cs", md.coSimulation), ("me", md.modelExchange)) if iface is not None]


def select_interface(md, path, kind: str | None = None, fmi_version: int | None = None) -> tuple[int, str, str]:
    """``(major, kind, model_identifier)`` of the interface to use.

    ``kind`` and ``fmi_version`` are honoured as given: asking for an interface or a version the FMU
    does not have is an error naming what it has. ``None`` means Co-Simulation when offered, else
    Model Exchange, and whatever version the FMU is.
    """
    major = fmi_major(md, path)
    if fmi_version is not None:
        try:
            want = int(fmi_version)
        except (TypeError, ValueError):
            want = None
        if want not in (2, 3):
            raise FmuUsageError(f"fmi_version = {fmi_version!r}: use 2 or 3")
        if want != major:
            raise FmuUsageError(f"FMU '{path}' is an FMI {md.fmiVersion} FMU, not FMI {want}; "
                                f"set fmi_version = {major} (plant.fmi_version in a scenario) or leave it out")
    have = offered(md)
    if not have:
        raise CorruptFmuError(f"FMU '{path}' declares neither a Co-Simulation nor a Model Exchange interface")
    if kind is None:
        kind = have[0]
    if kind not in ("cs", "me"):
        raise FmuUsageError(f"kind = {kind!r}: use 'cs' (Co-Simulation), 'me' (Model Exchange) or leave it out")
    if kind not in have:
        raise FmuUsageError(
            f"FMU '{path}' has no {KIND_NAME[kind]} interface; it offers only "
            f"{' and '.join(KIND_NAME[k] for k in have)}: set kind = {have[0]!r} "
            f"(plant.fmu_kind in a scenario) or leave it out")
    iface = md.coSimulation if kind == "cs" else md.modelExchange
    return major, kind, iface.modelIdentifier


def check_binary(path, names: list[str], major: int, ident: str) -> str:
    """The archive member of the binary for this platform, or NoBinaryError naming what there is."""
    lib = f"binaries/{PLATFORM[major]}/{ident}{SO}"
    if lib not in names:
        plats = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
        has_src = any(n.startswith("sources/") and n.endswith(".c") for n in names)
        hint = ("it has C sources: compile them with 'fmpy compile' (fmpy.util.compile_platform_binary)"
                if has_src else "rebuild the FMU on this platform (e.g. 'pneumo build-fmu')")
        raise NoBinaryError(
            f"FMU '{path}' has no binary for this platform ({lib} is missing; it has binaries for: "
            f"{', '.join(plats) or 'none'}); {hint}")
    return lib


_EXTRACTED: set[str] = set()
_EXTRACTED_LOCK = threading.Lock()

#: most bytes an FMU may extract to (the sum of its members' declared sizes, which zipfile enforces)
MAX_EXTRACTED_BYTES = 2 * 1024**3
#: most members an FMU archive may have
MAX_MEMBERS = 20_000


def check_extract_size(path, zf) -> None:
    """Refuse, before anything is written, an archive that would extract to more than
    :data:`MAX_EXTRACTED_BYTES` or has more than :data:`MAX_MEMBERS` members (a zip bomb)."""
    infos = zf.infolist()
    if len(infos) > MAX_MEMBERS:
        raise CorruptFmuError(f"FMU '{path}' has {len(infos)} archive members; the limit is {MAX_MEMBERS}")
    total = sum(i.file_size for i in infos)
    if total > MAX_EXTRACTED_BYTES:
        raise CorruptFmuError(f"FMU '{path}' would extract to {total / 1024**2:.0f} MiB; the limit is "
                              f"{MAX_EXTRACTED_BYTES / 1024**2:.0f} MiB")


def extract(path) -> str:
    """Extract the (checked) archive, but for :data:`NOT_EXTRACTED`, into a new temporary
    directory and return it.

    The directory is removed by :func:`remove_extracted` (``FmuPlant.close``) and, for whatever is
    left (an exception, Ctrl-C, SIGTERM through the CLI), when the interpreter exits."""
    d = tempfile.mkdtemp(prefix="pneumo_fmu_")
    with _EXTRACTED_LOCK:
        _EXTRACTED.add(d)
    try:
        with zipfile.ZipFile(path) as zf:
            check_extract_size(path, zf)
            zf.extractall(d, [i for i in zf.infolist() if not i.filename.startswith(NOT_EXTRACTED)])
    except BaseException as exc:
        remove_extracted(d)
        if isinstance(exc, (OSError, zipfile.BadZipFile)):
            raise CorruptFmuError(f"cannot extract FMU '{path}': {exc}") from None
        raise
    return d


def remove_extracted(d) -> None:
    """Delete an extracted FMU directory (idempotent)."""
    if not d:
        return
    shutil.rmtree(d, ignore_errors=True)
    with _EXTRACTED_LOCK:
        _EXTRACTED.discard(str(d))


@atexit.register
def _remove_all_extracted() -> None:
    for d in list(_EXTRACTED):
        remove_extracted(d)
