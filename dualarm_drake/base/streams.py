"""Standard streams made safe at a program's start.

A program started with a standard stream closed (``dualarm run ... 2>&-``) would otherwise open
its first file at that descriptor, and every warning would be written into it; git and other
trusted tools open ``/dev/null`` there first, and so does this.
"""

from __future__ import annotations

import os
import sys


def sanitize_std_fds() -> None:
    """Open ``/dev/null`` on each of the descriptors 0, 1, 2 that is closed, and give Python
    stream objects to the ones it started without (``sys.stdout is None``)."""
    for fd, mode in ((0, os.O_RDONLY), (1, os.O_WRONLY), (2, os.O_WRONLY)):
        try:
            os.fstat(fd)
        except OSError:
            null = os.open(os.devnull, mode)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)
    if sys.stdout is None:
        sys.stdout = open(1, "w", buffering=1, closefd=False)  # noqa: SIM115 (process-wide)
    if sys.stderr is None:
        sys.stderr = open(2, "w", buffering=1, closefd=False)  # noqa: SIM115
