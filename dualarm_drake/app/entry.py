"""The ``dualarm`` console script: standard streams made safe (``base.streams``) before
anything else runs, and a Ctrl-C while the command's module is still being imported (before
``cli.main`` installs its handlers) ends with the same one line as later, not a traceback.
"""

from __future__ import annotations

import sys

from dualarm_drake.base import exitcodes
from dualarm_drake.base.interrupt import Interrupted, StopOnSignal
from dualarm_drake.base.process import keep_single_threaded
from dualarm_drake.base.streams import sanitize_std_fds


def main() -> int:
    """Run ``dualarm`` (``cli.main``) on ``sys.argv``."""
    sanitize_std_fds()
    keep_single_threaded()  # before anything imports numpy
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
