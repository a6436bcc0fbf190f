"""This process's threads as the operating system counts them, and keeping it to one."""

from __future__ import annotations

import os
import threading


def thread_count() -> int:
    """The threads of this process: Linux's count (``/proc/self/stat``, which sees native
    threads such as a BLAS pool, as Python's own fork warning does), else Python's."""
    try:
        with open("/proc/self/stat", encoding="ascii") as f:
            text = f.read()
        # Field 20 (num_threads), counted after the ")" that ends the command name.
        return int(text.rsplit(")", 1)[1].split()[17])
    except (OSError, ValueError, IndexError):
        return threading.active_count()


SINGLE_THREADED_ENV = {"OPENBLAS_NUM_THREADS": "1"}
"""Set before numpy loads: numpy's OpenBLAS otherwise starts a thread pool at import, and the
runner forks its run processes from a warm process, which must have no other thread (a fork
of a threaded process can deadlock in the child). The control loop's matrices are 14 x 14 at
most, and the compiled kernels do not call BLAS: one thread loses nothing."""


def keep_single_threaded() -> None:
    """Put ``SINGLE_THREADED_ENV`` into the environment (a value the user set is kept)."""
    for key, value in SINGLE_THREADED_ENV.items():
        os.environ.setdefault(key, value)
