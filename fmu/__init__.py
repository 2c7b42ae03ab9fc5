"""FMUs of the pneumatic plant: building (:mod:`fmu.build`) and the uniform FMPy-based plant
interface used by the co-simulation master (:mod:`fmu.loader`); errors in :mod:`fmu.errors`."""
