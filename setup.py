"""Build hook: a ``build_prebuilt`` step of ``build`` compiles the C kernels and the default FMUs.

The compiled files go into ``common/_prebuilt`` of the wheel (``pip install .``) or of the source
tree (``pip install -e .``); see pneumo_cli/prebuild.py. Set ``PNEUMO_NO_PREBUILD=1`` to install
without them (the first run then compiles, with gcc or ``$CC``).

It is a command of its own rather than an override of ``build_py``: setuptools' editable install
silences any error of a customised ``build_py`` (a warning among pages of output, then "Successfully
installed"), so a failed compile went unnoticed until the first run; other sub-commands of ``build``
are run plainly, and their errors stop the install.
"""
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from setuptools import Command, setup
from setuptools.command.build import build
from setuptools.errors import SetupError

ROOT = Path(__file__).resolve().parent


class build_prebuilt(Command):  # noqa: N801 - setuptools' command naming
    description = "compile the C kernels and the default built-in FMUs into common/_prebuilt"
    user_options: list = []

    def initialize_options(self):
        self.build_lib = None
        self.editable_mode = False  # set by setuptools' editable_wheel: then into the source tree
        self._outputs: list[str] = []

    def finalize_options(self):
        self.set_undefined_options("build", ("build_lib", "build_lib"))

    def run(self):
        if os.environ.get("PNEUMO_NO_PREBUILD"):
            print("pneumo-cosim: PNEUMO_NO_PREBUILD is set: no prebuilt kernels or FMUs", file=sys.stderr)
            return
        base = ROOT if self.editable_mode else Path(self.build_lib)
        target = base / "common" / "_prebuilt"
        # built next to the old folder and swapped in: a failed build keeps the prebuilt files that work
        fresh = target.with_name("_prebuilt.new")
        shutil.rmtree(fresh, ignore_errors=True)
        with tempfile.TemporaryDirectory(prefix="pneumo_prebuild_") as cache:
            env = dict(os.environ, PNEUMO_CACHE=cache,
                       PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
            res = subprocess.run([sys.executable, "-m", "pneumo_cli.prebuild", str(fresh)], cwd=ROOT, env=env,
                                 capture_output=True, text=True)
        sys.stderr.write(res.stdout + res.stderr)
        if res.returncode != 0:
            shutil.rmtree(fresh, ignore_errors=True)
            raise SetupError("pneumo-cosim: compiling the kernels and built-in FMUs failed (see above); "
                             "install gcc or set CC to a C compiler, or set PNEUMO_NO_PREBUILD=1 to "
                             "compile them on first use instead")
        shutil.rmtree(target, ignore_errors=True)  # entries of older sources would only take room
        fresh.rename(target)
        if not self.editable_mode:
            self._outputs = [str(p) for p in target.rglob("*") if p.is_file()]

    def get_outputs(self):
        return self._outputs

    def get_source_files(self):
        return []


class build_with_prebuilt(build):  # noqa: N801
    sub_commands = [*build.sub_commands, ("build_prebuilt", None)]


setup(cmdclass={"build": build_with_prebuilt, "build_prebuilt": build_prebuilt})
