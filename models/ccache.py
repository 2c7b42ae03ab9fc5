"""Moved to :mod:`common.ccache` (it builds every package's kernels); kept as a re-export."""
from common.ccache import CBuildError, build_library, cache_dir  # noqa: F401
