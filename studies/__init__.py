"""The paper's studies and the reproduction report, built on the :mod:`cosim` API.

``report`` (``pneumo report``: report.md and its figures), ``readme_numbers`` (the README's measured
blocks), ``study`` (the lattice and ensemble studies), ``estimator_study``, ``mrac_study``,
``ripple_study``, ``fmu_study`` (the FMU's linearisation against the model's), ``identify_detrend``,
``reference_doc`` (docs/reference.md) and ``steps`` (progress lines of long commands).
"""
import sys as _sys

if _sys.argv and _sys.argv[0] == "-m":
    # python -m studies.estimator_study ...: Ctrl-C during the imports
    from common.signals import quiet_startup

    quiet_startup()
