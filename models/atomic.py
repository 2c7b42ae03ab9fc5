"""Moved to :mod:`common.atomic` (atomic writing is not about the plant); kept as a re-export."""
from common.atomic import (atomic_output, atomic_write_bytes, atomic_write_json, atomic_write_text,  # noqa: F401
                           check_new_file, new_work_dir, replace_dir, save_figure)
