"""Helpers shared by every package of the project and specific to none (not the plant, not the
controller): atomic file output (:mod:`common.atomic`) and the cache of compiled C kernels
(:mod:`common.ccache`)."""
