"""The ``pneumo`` command line.

Every sub-command lives in :mod:`pneumo_cli.commands`; this module only dispatches and maps errors to
exit codes, so that no raw traceback reaches the user:

* bad input (``ValueError``, ``OSError``, usage errors): one line naming the problem, exit code 2;
* Ctrl-C (SIGINT) or SIGTERM: ``interrupted`` (with where the partial results are), exit code 130
  (143 for SIGTERM); clean-up code (``finally``, context managers) runs as for Ctrl-C;
* anything else (a bug): one line with the error and the path of a log file holding the
  traceback, exit code 1.

The console script (``pneumo``, ``python -m pneumo_cli(.cli)``: :func:`script`) then ends the process
with :func:`exit_now`: the exit handlers run and the output is flushed, the interpreter's tear-down
of every module is skipped. It also sets, unless the user has set them:

* :data:`ONE_THREAD`: the numerical libraries' thread pools at one thread;
* ``PYDANTIC_DISABLE_PLUGINS=__all__``: pydantic does not scan every installed package's entry
  points for its plugins when the scenario model is built (~5 ms of each command, with ~90
  packages installed); the project uses no pydantic plugin. A user who wants one sets the
  variable (to ``""`` for all plugins, or to the names of those to leave out).
"""
from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import time
from pathlib import Path

from common import signals

# Order is the order shown by ``pneumo --help``.
COMMAND_MODULES = [
    "demo",
    "run",
    "scenarios",
    "params",
    "linearize",
    "identify",
    "build_fmu",
    "export_ssp",
    "export_modelica",
    "sweep",
    "study",
    "fmu",
    "report",
]

EXIT_USAGE = 2
EXIT_BUG = 1
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


from common.signals import Terminated  # noqa: E402,F401 - its former home


class _Parser(argparse.ArgumentParser):
    """Usage errors on one line (``pneumo run: error: ... (see 'pneumo run --help')``), exit 2;
    help in plain words with the defaults (:class:`common.helpformat.HelpFormatter`)."""

    def __init__(self, *args, **kwargs):
        from common.helpformat import HelpFormatter

        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


class _VersionAction(argparse.Action):
    """``--version``, the version looked up only when asked (importlib.metadata costs every other
    command ~50 ms of start-up)."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="show the program's version number and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        sys.stdout.write(f"pneumo {version()}\n")
        parser.exit()


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``pneumo`` parser with every command, or with the command module ``only`` alone (what
    :func:`main` parses ``pneumo run ...`` with: the other command modules, some of which import
    numpy at their top, are not imported)."""
    parser = _Parser(
        prog="pneumo",
        description="Pneumatic servo-actuator co-simulation and adaptive control (Bobrow & Jabbari). "
                    "'pneumo COMMAND --help' explains a command.",
    )
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES if only is None else [only]:
        try:
            module = importlib.import_module(f"pneumo_cli.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"pneumo_cli.commands.{name}":
                continue  # command not available in this build
            raise
        module.register(sub)
    return parser


def version() -> str:
    """The installed package's version (pyproject.toml's in a source tree)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as _v

    try:
        return _v("pneumo-cosim")
    except PackageNotFoundError:
        import re

        text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
        m = re.search(r'^version\s*=\s*"([^"]+)"', text, re.M)
        return m.group(1) if m else "unknown"


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (pydantic and other multi-line messages joined by '; ')."""
    text = str(exc).strip() or type(exc).__name__
    parts = [ln.strip() for ln in text.splitlines() if ln.strip()]
    out = parts[0] if parts else text
    for p in parts[1:]:
        out += (" " if out.endswith(":") else "; ") + p
    return out


def os_error_text(exc: OSError) -> str:
    """``'PATH': reason`` for an OSError that carries a file name (no ``[Errno N]`` noise)."""
    if exc.filename is None or not exc.strerror:
        return one_line(exc)
    name = exc.filename
    if isinstance(exc, FileNotFoundError):
        return f"'{name}' does not exist; check the path"
    if isinstance(exc, FileExistsError):
        return f"'{name}' exists and is not a folder; give another path"
    if isinstance(exc, PermissionError):
        return f"'{name}': permission denied"
    if isinstance(exc, IsADirectoryError):
        return f"'{name}' is a folder; give a file"
    if isinstance(exc, NotADirectoryError):
        return f"'{name}': a part of the path is a file, not a folder"
    return f"'{name}': {exc.strerror}"


def _undecodable_file(args) -> str | None:
    """The first file named on the command line that is not UTF-8 text (for a bare codec error)."""
    for v in vars(args).values():
        for s in (v if isinstance(v, list) else [v]):
            if isinstance(s, str) and s and os.path.isfile(s):
                try:
                    with open(s, "rb") as fh:
                        fh.read(10_000_000).decode("utf-8")
                except UnicodeDecodeError:
                    return s
                except OSError:
                    pass
    return None


def _log_dir() -> Path:
    from common.cachedir import cache_subdir

    return cache_subdir("logs")


def write_crash_log(command: str, argv, exc: BaseException) -> str:
    """Write the traceback of an unexpected error to a log file; returns its path (or a note)."""
    import traceback

    from common.atomic import atomic_write_text

    text = (f"pneumo {command}: unexpected error at {time.strftime('%Y-%m-%d %H:%M:%S')}\n"
            f"argv: {list(argv) if argv is not None else sys.argv[1:]}\n"
            + "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
    for d in (_log_dir(), Path(os.environ.get("TMPDIR", "/tmp"))):
        try:
            d.mkdir(parents=True, exist_ok=True)
            p = d / f"pneumo-{command or 'main'}-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
            atomic_write_text(p, text)
            return str(p)
        except OSError:
            continue
    return "(no log file could be written)"


#: the options that name what a command writes (every other file argument is an input)
OUTPUT_OPTIONS = ("out", "plot", "history")


def _check_out(args) -> None:
    """``--out ''`` refused; an output that is one of the command's input files refused
    (``fmu simulate X.fmu --out X.fmu``, ``identify d.csv --plot d.csv`` ...)."""
    out = getattr(args, "out", None)
    if isinstance(out, str) and not out.strip():
        raise ValueError("--out '': give the name of the output file or folder")
    inputs = {k: v for k, v in vars(args).items()
              if k not in OUTPUT_OPTIONS and isinstance(v, str) and v and os.path.isfile(v)}
    for flag in OUTPUT_OPTIONS:
        target = getattr(args, flag, None)
        if not (isinstance(target, str) and target and os.path.isfile(target)):
            continue
        for name, path in inputs.items():
            try:
                same = os.path.samefile(target, path)
            except OSError:
                same = False
            if same:
                raise ValueError(f"--{flag} '{target}' is the input data file '{path}' ({name}); writing it would "
                                 "destroy the input: give another file name")


def main(argv: list[str] | None = None) -> int:
    """Signals: the first SIGINT / SIGTERM interrupts, later ones never interrupt the clean-up
    (:mod:`common.signals`); a signal at any moment, even while the parser imports the commands,
    gives one line and exit 130 / 143."""
    with signals.handling():
        try:
            return _main(argv)
        except KeyboardInterrupt:
            return _interrupted_at_start(argv)
        except BrokenPipeError:
            return _broken_pipe()
        except Exception:
            # the signal's KeyboardInterrupt can reach us as another error: numpy's C-extension
            # import turns it into an ImportError while the parser imports the commands
            if signals.count():
                return _interrupted_at_start(argv)
            raise


def _interrupted_at_start(argv) -> int:
    words = [a for a in (sys.argv[1:] if argv is None else argv) if not a.startswith("-")]
    _interrupted_line(words[0] if words and words[0] in _command_names() else "main", None)
    return _interrupt_code(None)


def _command_names() -> set[str]:
    return {m.replace("_", "-") for m in COMMAND_MODULES} | {"sweep-plot"}


def _interrupt_code(exc) -> int:
    return EXIT_TERMINATED if isinstance(exc, Terminated) or signals.first() == signal.SIGTERM else EXIT_INTERRUPTED


def _interrupted_line(name: str, where) -> None:
    signals.stderr_line(f"pneumo {name}: interrupted" + (f"; partial results in {where}" if where else ""))


def _broken_pipe() -> int:
    """The reader of stdout went away (``pneumo scenarios | head -1``): not an error of ours."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes stdout at exit
    except (OSError, ValueError):
        pass
    return 0


def _single_command(argv) -> str | None:
    """The command module of ``pneumo NAME ...`` when NAME is the first word and names a command
    of its own module (``sweep-plot``, ``--help``, a typo: None, the whole parser)."""
    words = sys.argv[1:] if argv is None else argv
    name = words[0].replace("-", "_") if words else ""
    return name if name in COMMAND_MODULES else None


def _main(argv: list[str] | None = None) -> int:
    only = _single_command(argv)
    # only the command given is imported: ``pneumo run`` starts its plot process ~0.1 s sooner
    parser = build_parser(only=only) if only else build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    name = getattr(args, "command", None) or "main"
    args.argv = list(sys.argv[1:] if argv is None else argv)  # a command that reruns itself in a child
    try:
        _check_out(args)
        return int(args.func(args) or 0)
    except BrokenPipeError:
        return _broken_pipe()
    except UnicodeDecodeError as exc:
        bad = _undecodable_file(args)
        where = f"'{bad}' is not UTF-8 text" if bad else f"an input file is not UTF-8 text ({exc})"
        print(f"pneumo {name}: error: {where}; save it as UTF-8", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"pneumo {name}: error: {os_error_text(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as exc:
        print(f"pneumo {name}: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        _interrupted_line(name, getattr(exc, "out", None))
        return _interrupt_code(exc)
    except MemoryError:
        print(f"pneumo {name}: error: out of memory; make the run smaller (duration, sweep size)",
              file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:  # noqa: BLE001 - last resort: never a raw traceback
        if signals.count():  # an interrupt that surfaced as another error (see main)
            _interrupted_line(name, None)
            return _interrupt_code(exc)
        log = write_crash_log(name, argv, exc)
        print(f"pneumo {name}: internal error: {type(exc).__name__}: {one_line(exc)} "
              f"(traceback in {log}; please report it)", file=sys.stderr)
        return EXIT_BUG


def exit_now(code: int):
    """End the process with ``code`` without the interpreter's tear-down of every module.

    The exit handlers (``atexit``: the extracted FMUs' folders, logging) run and stdout/stderr are
    flushed as at a normal exit; what is skipped is the freeing of every module's objects one by
    one, about 0.1 s of CPU after a run (as long as numpy's import) spent on memory the OS frees
    anyway. The commands close every file they write, so nothing else is lost. With other threads
    still running, the normal exit (which waits for them)."""
    import atexit
    import threading

    run_exitfuncs = getattr(atexit, "_run_exitfuncs", None)  # CPython's; elsewhere the normal exit
    if run_exitfuncs is None or threading.active_count() > 1:
        sys.exit(code)
    run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a reader that went away, a closed stream
            pass
    os._exit(code)


#: the numerical libraries' thread pools at one thread in the command line: its matrices are at
#: most 16 x 16 (no BLAS call is worth a thread), while OpenBLAS's pool, started as numpy is
#: imported, costs CPU beside the plot process on a two-core machine (``python -c "import
#: numpy"``: 0.155 s of CPU with the pool, 0.109 s without, best of 12). The results are the same
#: bit for bit (results.csv of paper-fig7 and paper-order3-robust compared).
ONE_THREAD = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


#: pydantic's switch of its plugin scan, and the value that skips it (module docstring)
NO_PYDANTIC_PLUGINS = ("PYDANTIC_DISABLE_PLUGINS", "__all__")


def script() -> None:
    """The ``pneumo`` console script and ``python -m pneumo_cli(.cli)``: :func:`main`, then
    :func:`exit_now`. A user's own setting of :data:`ONE_THREAD`'s variables and of
    :data:`NO_PYDANTIC_PLUGINS`'s is kept."""
    for name in ONE_THREAD:
        os.environ.setdefault(name, "1")  # before numpy's import (the commands import it)
    os.environ.setdefault(*NO_PYDANTIC_PLUGINS)
    try:
        code = main()
    except SystemExit as exc:  # argparse's --help, --version and usage errors: their code, as sys.exit gives it
        code = _exit_code(exc.code)
    exit_now(code)


def _exit_code(code) -> int:
    """The process's exit status for ``sys.exit(code)``: None 0, an int itself, anything else
    printed on stderr and 1 (what the interpreter does)."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    signals.stderr_line(str(code))
    return 1


if __name__ == "__main__":  # pragma: no cover
    script()
