"""The ``dualarm`` console script: standard streams made safe (``base.streams``) before
anything else runs, and a Ctrl-C while the command's module is still being imported (before
``cli.main`` installs its handlers) ends with the same one line as later, not a traceback.
"""

from __future__ import annotations

import os
import signal
import sys


def _interrupted_at_start(signum: int, frame) -> None:
    """A signal while this module's own imports run: nothing is written yet, so end at once
    with the line and exit code the later handlers give (``StopOnSignal`` replaces this)."""
    try:
        os.write(2, f"dualarm: interrupted by {signal.Signals(signum).name}\n".encode())
    except OSError:
        pass
    os._exit(128 + signum)


for _signum in (signal.SIGINT, signal.SIGTERM):
    signal.signal(_signum, _interrupted_at_start)

from dualarm_drake.base import exitcodes  # noqa: E402 (after the handlers above)
from dualarm_drake.base.interrupt import Interrupted, StopOnSignal  # noqa: E402
from dualarm_drake.base.process import keep_single_threaded  # noqa: E402
from dualarm_drake.base.streams import sanitize_std_fds  # noqa: E402


def main() -> int:
    """Run ``dualarm`` (``cli.main``) on ``sys.argv``."""
    sanitize_std_fds()
    keep_single_threaded()  # before anything imports numpy
    # The command's module (numpy, numba, ...) is imported under ``_interrupted_at_start``:
    # an exception raised inside an extension module's initialisation can leave it half made,
    # and the interpreter's finalisation then crashes on it (a double free, a segfault).
    from dualarm_drake.app.cli import main as cli_main

    # Python's own handlers again, for StopOnSignal to restore when the command is done.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        # SIGINT and SIGTERM raise Interrupted from here on; cli.main installs its own
        # handlers inside this block, so no moment of the start is left to Python's defaults.
        with StopOnSignal("raise"):
            return cli_main()
    except (Interrupted, KeyboardInterrupt) as err:
        signum = err.signum if isinstance(err, Interrupted) else 2
        print(f"dualarm: interrupted by {exitcodes.signal_name(signum)}", file=sys.stderr)
        # What the command opened was closed as the exception unwound; ending without the
        # interpreter's finalisation spares an extension module interrupted mid-import
        # (pydrake is imported lazily) from being torn down half made.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(exitcodes.for_signal(signum))


if __name__ == "__main__":
    sys.exit(main())
