"""Session fixtures shared by the test modules: the built-in plant FMUs (tests/fmu_fixtures.py,
built once per session) and the small C test FMUs (tests/c_fmus.py)."""
from c_fmus import (arm3_2, arm3_2_me, arm3_3, arm3_3_me, ball2, ball2_me, ball3, ball3_me, crashy2,  # noqa: F401
                    linear3, linear3_me, osc2, osc3, ss3, static2, static3)
from fmu_fixtures import all_fmus, fmu_cache, fmu_cs2, fmu_cs3, fmu_me3  # noqa: F401
