"""Build hook: ``build_py`` also compiles the C kernels and the default built-in FMUs.

The compiled files go into ``common/_prebuilt`` of the wheel (``pip install .``) or of the source
tree (``pip install -e .``); see pneumo_cli/prebuild.py. Set ``PNEUMO_NO_PREBUILD=1`` to install
without them (the first run then compiles, with gcc or ``$CC``).
"""
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.errors import SetupError

ROOT = Path(__file__).resolve().parent


class build_py_prebuilt(build_py):  # noqa: N801 - setuptools' command naming
    def run(self):
        super().run()
        if os.environ.get("PNEUMO_NO_PREBUILD"):
            print("pneumo-cosim: PNEUMO_NO_PREBUILD is set: no prebuilt kernels or FMUs", file=sys.stderr)
            return
        base = ROOT if self.editable_mode else Path(self.build_lib)
        target = base / "common" / "_prebuilt"
        shutil.rmtree(target, ignore_errors=True)  # entries of older sources would only take room
        with tempfile.TemporaryDirectory(prefix="pneumo_prebuild_") as cache:
            env = dict(os.environ, PNEUMO_CACHE=cache,
                       PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
            res = subprocess.run([sys.executable, "-m", "pneumo_cli.prebuild", str(target)], cwd=ROOT, env=env,
                                 capture_output=True, text=True)
        sys.stderr.write(res.stdout + res.stderr)
        if res.returncode != 0:
            raise SetupError("pneumo-cosim: compiling the kernels and built-in FMUs failed (see above); "
                             "install gcc or set CC to a C compiler, or set PNEUMO_NO_PREBUILD=1 to "
                             "compile them on first use instead")


setup(cmdclass={"build_py": build_py_prebuilt})
