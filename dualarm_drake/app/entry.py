"""The ``dualarm`` console script: standard streams made safe before anything else runs.

A program started with a standard stream closed (``dualarm run ... 2>&-``) would otherwise open
its first file at that descriptor, and every warning would be written into it; git and other
trusted tools open ``/dev/null`` there first, and so does this. A Ctrl-C while the command's
module is still being imported (before ``cli.main`` installs its handlers) ends with the same
one line as later, not a traceback.
"""

from __future__ import annotations

import os
import sys

from dualarm_drake.base import exitcodes
from dualarm_drake.base.interrupt import Interrupted, StopOnSignal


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


def main() -> int:
    """Run ``dualarm`` (``cli.main``) on ``sys.argv``."""
    sanitize_std_fds()
    try:
        # SIGINT and SIGTERM raise Interrupted from here on; cli.main installs its own
        # handlers inside this block, so no moment of the start is left to Python's defaults.
        with StopOnSignal("raise"):
            from dualarm_drake.app.cli import main as cli_main

            return cli_main()
    except (Interrupted, KeyboardInterrupt) as err:
        signum = err.signum if isinstance(err, Interrupted) else 2
        print(f"dualarm: interrupted by {exitcodes.signal_name(signum)}", file=sys.stderr)
        return exitcodes.for_signal(signum)


if __name__ == "__main__":
    sys.exit(main())
