"""What every FMU build module shares: identifiers, source lists, compiler flags, tolerances and
the solvers of the Co-Simulation FMUs (re-exported by :mod:`fmu.build`)."""
from __future__ import annotations

from pathlib import Path

from .fmpy_import import import_fmpy

fmpy = import_fmpy()  # without its ldconfig run (fmu/fmpy_import.py)

C_DIR = Path(__file__).resolve().parent / "c"
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
# -std=c99: the shipped sources are strict C99 (tests/test_fmu_hygiene.py compiles them with
# -pedantic-errors); -fvisibility=hidden: only the fmi2*/fmi3* functions, which the FMI headers mark
# visibility("default"), are exported, so two FMUs in one process cannot bind each other's
# internals (plant_*, core_*, CasADi's evaluate/start).
# -fno-math-errno: sqrt becomes the bare instruction (the code never reads errno; the values are
# the same), measured in issue 15.
# -freciprocal-math: a division by a value used several times becomes one reciprocal and products;
# CasADi's derivative code divides by the same volumes, pressures and lengths dozens of times per
# Jacobian (-10 % of the step, issue 15). Values change in the last bit only (accuracy tests).
# Not -fno-signed-zeros: it let GCC fold v * 0.0 to 0.0 and so remove the solver's old finiteness
# check, which was all of its apparent 7 % gain (issue 15; tests/test_fmu_errors.py caught it).
#: the flags that change the numbers (recorded as compilerOptions in the FMI 3 buildDescription.xml:
#: a rebuild from the sources with other flags differs in the last bits)
NUMERIC_CFLAGS = ["-O2", "-fno-math-errno", "-freciprocal-math"]
CFLAGS = ["-std=c99", *NUMERIC_CFLAGS, "-fPIC", "-shared", "-fvisibility=hidden"]
BUILD_FORMAT = 6  # bump to invalidate caches when the layout of the archive changes

MODEL_NAME = "pneumo_plant"
IDENTIFIERS = {(2, "cs"): "pneumo_plant_cs2", (3, "cs"): "pneumo_plant_cs3", (3, "me"): "pneumo_plant_me3"}
#: binaries/<platform> folder of this machine: FMPy's FMI 2 platform name and FMI 3 platform tuple
PLATFORM_DIR = {2: fmpy.platform, 3: fmpy.platform_tuple}
#: file name suffix of the FMU binaries on this machine (.so, .dylib, .dll): FMPy's
SHARED_LIB_EXT = fmpy.sharedLibraryExtension

# Default tolerances of the Co-Simulation solver, on the scaled states (pressures in 1e5 Pa,
# temperatures in 300 K). Chosen so that trajectories match models.simulate to 1e-6 (see
# tests/test_fmu_accuracy.py) at a cost of about one internal step per 1/9100 s doStep.
DEFAULT_RTOL = 1e-8
DEFAULT_ATOL = 1e-8
DEFAULT_MAX_STEPS = 100000
#: range of the solver_rtol / solver_atol parameters
SOLVER_TOL_MIN, SOLVER_TOL_MAX = 1e-15, 0.1

#: Integration methods of the CS FMUs (``build_fmu(solver=...)``; see fmu/c/plant_solver.h), with
#: their PLANT_SOLVER numbers and the names the modelDescription.xml uses.
SOLVERS = {"ros4l": (4, "ROS4 L-stable Rosenbrock"), "rodas4": (0, "RODAS4 Rosenbrock"),
           "ra3pw": (1, "ROS3PW Rosenbrock-W"), "ra34pw2": (2, "ROS34PW2 Rosenbrock-W")}
DEFAULT_SOLVER = "ros4l"

#: the C sources of every plant FMU: the FMI shim of its version, the shared instance module, the
#: model file and its solver, CasADi's generated model functions (the Model Exchange FMU is the FMI
#: 3.0 set built with PLANT_INTERFACE_ME)
COMMON_SOURCES = ["fmi_instance.c", "plant_core.c", "plant_solver.c", "plant_model.c"]
SOURCES = {2: ["fmi2_functions.c", *COMMON_SOURCES], 3: ["fmi3_functions.c", *COMMON_SOURCES]}
HEADERS = ["fmi_instance.h", "fmi_model.h", "plant_core.h", "plant_solver.h", "plant_model.h", "plant_config.h",
              "glibc_compat.h", "rosenbrock.h"]
GLIBC_COMPAT = "glibc_compat.h"

#: Relative tolerance written to the DefaultExperiment: the CS solver's default (so a master that
#: passes it changes nothing) and, for Model Exchange, what keeps an importing tool's variable-step
#: integrator within about 1e-6 of the reference (FMPy's default 1e-5 gives 1e-4 relative error).
EXPERIMENT_TOLERANCE = 1e-8
#: communication step of the DefaultExperiment (the paper's 9.1 kHz)
EXPERIMENT_STEP = 1.0 / 9100.0

BIG = 1.7976931348623157e308  # DBL_MAX: "no bound" in the C range tables


def num(x: float) -> str:
    """A float as written in the XML and C files: ``repr`` (round-trips exactly)."""
    return repr(float(x))
