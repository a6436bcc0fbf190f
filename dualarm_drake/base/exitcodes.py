"""The exit codes of every ``dualarm`` command, and the one rule that picks them.

======  ======================================================================================
code    meaning
======  ======================================================================================
0       done, and every run complete
2       bad input, or an OS error (unwritable output, unreadable scenario file, ...); one line
        names the path or field. When it happens before the first run starts nothing is
        written.
3       some run stopped early (a guard, a solver error, a lost LCM station) or failed; the
        count is printed and the partial results are written, marked ``complete: false``.
        ``dualarm station``: its cabinets had to hold (the controller fell silent)
130     interrupted by SIGINT (Ctrl-C); partial results kept and marked ``complete: false``
143     interrupted by SIGTERM (a job scheduler's kill); the same
======  ======================================================================================

``run``, ``sweep`` and ``reproduce`` pick theirs with ``outcome``.
"""

from __future__ import annotations

import signal

OK = 0
BAD_INPUT = 2
INCOMPLETE = 3
SIGNAL_BASE = 128
"""A command stopped by signal N exits 128 + N, as a shell reports a process killed by it."""


def for_signal(signum: int) -> int:
    """The exit code of a command stopped by ``signum`` (130 SIGINT, 143 SIGTERM)."""
    return SIGNAL_BASE + int(signum)


def outcome(runs: int, incomplete: int, signum: int | None = None) -> int:
    """The exit code of a command that ran ``runs`` runs of which ``incomplete`` stopped
    early or failed, and that was interrupted by ``signum`` (None: not interrupted).

    An interrupt wins (the caller asked to stop, whatever the runs did); otherwise 3 if any
    run is incomplete, else 0.
    """
    if not 0 <= incomplete <= runs:
        raise ValueError(f"incomplete = {incomplete} must be in [0, runs = {runs}]")
    if signum is not None:
        return for_signal(signum)
    return INCOMPLETE if incomplete else OK


def summary(runs: int, incomplete: int) -> str:
    """``"3 of 16 runs stopped early or failed"`` / ``"all 16 runs complete"``."""
    noun = "run" if runs == 1 else "runs"
    if incomplete:
        return f"{incomplete} of {runs} {noun} stopped early or failed"
    return f"all {runs} {noun} complete" if runs != 1 else "the run is complete"


def signal_name(signum: int) -> str:
    """``"SIGINT"`` for 2, ``"SIGTERM"`` for 15."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"
