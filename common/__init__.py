"""Helpers shared by every package of the project and specific to none (not the plant, not the
controller): atomic file output (:mod:`common.atomic`), the cache folder (:mod:`common.cachedir`),
the cache of compiled C kernels (:mod:`common.ccache`) and the command line's handling of Ctrl-C /
SIGTERM (:mod:`common.signals`)."""
