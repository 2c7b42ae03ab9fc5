"""Figure functions for tests/test_plot_worker.py that behave differently in the plot process
(its pid is not the test's): the failures of the child, reproduced on purpose."""
from __future__ import annotations

import os
import time

from common.atomic import atomic_write_text


def write(path, parent: int) -> None:
    atomic_write_text(path, f"drawn by {'the test' if os.getpid() == parent else 'a child'}\n")


def fail_in_child(path, parent: int) -> None:
    if os.getpid() != parent:
        raise RuntimeError("no ink in the child")
    write(path, parent)


def die_in_child(path, parent: int) -> None:
    if os.getpid() != parent:
        os._exit(7)
    write(path, parent)


def always_fail(path, parent: int) -> None:
    raise RuntimeError("no ink anywhere")


def slow(path, parent: int, seconds: float = 60.0) -> None:
    time.sleep(seconds)
    write(path, parent)
