"""Build an FMI 2.0 CS FMU from a pythonfmu source file (a third-party tool from PyPI)."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

RESOURCES = Path(__file__).resolve().parent / "resources" / "third_party"


def build_pythonfmu(source: Path, out_dir: Path) -> Path:
    pytest.importorskip("pythonfmu")
    exe = Path(sys.executable).parent / "pythonfmu"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "pythonfmu"]
    src = out_dir / source.name
    shutil.copy(source, src)
    subprocess.run(cmd + ["build", "-f", str(src), "-d", str(out_dir)], check=True, capture_output=True, cwd=out_dir)
    fmus = sorted(out_dir.glob("*.fmu"), key=lambda p: p.stat().st_mtime)
    assert fmus, f"pythonfmu built no FMU from {source}"
    return fmus[-1]
