"""Every file the packages write goes through common.atomic (issue 22 item 6).

The source of each package is scanned for the calls that write a file themselves: ``open`` with a
writing mode, ``Path.write_text`` / ``write_bytes``, and ``savefig`` / ``to_csv`` / ``to_parquet`` /
``savetxt`` / ``json.dump`` / ``tofile`` onto anything but an in-memory buffer or the temporary
path of ``common.atomic.atomic_output``. The exceptions are named below with the reason: temporary
files inside an output that is itself moved into place atomically, and streams.
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("common", "models", "fmu", "controller", "cosim", "studies", "pneumo_cli")
#: the one module that writes
WRITER = "common/atomic.py"
#: in-memory buffers and atomic_output's temporary path, by the names the sources give them
BUFFERS = {"buf", "pbuf", "tmp"}
#: (file, function): why it may write directly
ALLOWED = {
    ("fmu/build.py", "_build"): "the FMU's files in a temporary folder, zipped and written atomically",
    ("fmu/controller_build.py", "_build"): "the controller FMU's files in a temporary folder, zipped and "
                                           "written atomically",
    ("fmu/ccode.py", "generate_model_code"): "the generated C source in that temporary folder",
    ("fmu/fmulog.py", "open"): "a log stream, appended line by line as the FMU reports",
    ("cosim/outdir.py", "lock"): "the lock file beside a run folder (flock; it holds no content)",
    ("cosim/runner.py", "_run_locked"): "the empty fmu.log inside the run's work folder (moved into place)",
    ("cosim/isolation.py", "rows_buffer"): "the header beside the rows file, in the isolated child's temporary folder",
    ("cosim/isolation.py", "run_command_isolated"): "the child's stdout / stderr in its temporary folder",
}
WRITE_METHODS = {"write_text", "write_bytes"}
TARGET_METHODS = {"savefig", "to_csv", "to_parquet", "savetxt", "dump", "tofile"}


def _writes(tree: ast.AST):
    """``(function name, line, what)`` of every direct write in a module's tree."""
    found = []

    def visit(node, func):
        for child in ast.iter_child_nodes(node):
            name = child.name if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)) else func
            if isinstance(child, ast.Call):
                what = _direct_write(child)
                if what:
                    found.append((name, child.lineno, what))
            visit(child, name)

    visit(tree, "<module>")
    return found


def _direct_write(call: ast.Call) -> str | None:
    f = call.func
    if isinstance(f, ast.Name) and f.id == "open":
        mode = call.args[1] if len(call.args) > 1 else next((k.value for k in call.keywords if k.arg == "mode"), None)
        if isinstance(mode, ast.Constant) and isinstance(mode.value, str) and set(mode.value) & set("wax+"):
            return f"open(..., {mode.value!r})"
        return None
    if not isinstance(f, ast.Attribute):
        return None
    if f.attr in WRITE_METHODS:
        return f".{f.attr}()"
    if f.attr in TARGET_METHODS:
        # np.savetxt(target, ...) and json.dump(obj, target) name the target in another place
        pos = 1 if f.attr == "dump" else 0
        target = call.args[pos] if len(call.args) > pos else None
        if isinstance(target, ast.Name) and target.id in BUFFERS:
            return None
        if f.attr == "dump" and not (isinstance(f.value, ast.Name) and f.value.id == "json"):
            return None
        return f".{f.attr}({ast.unparse(target) if target is not None else ''})"
    return None


def _sources():
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            rel = p.relative_to(ROOT).as_posix()
            if rel != WRITER and "_prebuilt" not in rel:
                yield rel, p


@pytest.mark.parametrize("package", PACKAGES)
def test_packages_write_through_common_atomic(package):
    bad = []
    for rel, p in _sources():
        if not rel.startswith(package + "/"):
            continue
        for func, line, what in _writes(ast.parse(p.read_text(), rel)):
            if (rel, func) not in ALLOWED:
                bad.append(f"{rel}:{line} in {func}(): {what}")
    assert not bad, ("write these through common.atomic (atomic_write_text/bytes/json/csv, save_figure, "
                     "atomic_output), or name the exception in ALLOWED with its reason:\n" + "\n".join(bad))


def test_the_scan_sees_a_direct_write():
    tree = ast.parse("def f(p, fig, df):\n    p.write_text('x')\n    fig.savefig(p)\n    df.to_csv(buf)\n"
                     "    with open(p, 'w') as fh:\n        json.dump({}, fh)\n    open(p).read()\n")
    assert [(fn, what) for fn, _, what in _writes(tree)] == [
        ("f", ".write_text()"), ("f", ".savefig(p)"), ("f", "open(..., 'w')"), ("f", ".dump(fh)")]


def test_every_exception_is_still_needed():
    used = set()
    for rel, p in _sources():
        used |= {(rel, func) for func, _, _ in _writes(ast.parse(p.read_text(), rel))}
    assert not set(ALLOWED) - used, f"no longer needed, remove from ALLOWED: {sorted(set(ALLOWED) - used)}"
