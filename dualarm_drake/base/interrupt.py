"""SIGINT / SIGTERM as a stop request: the run ends at the current step with its partial result.

``StopOnSignal`` installs handlers for the duration of a ``with`` block. In ``flag`` mode (a
single run, a sweep worker) the first signal only records itself; the simulator's monitor
polls the instance (it is the ``should_stop`` callable of ``simulate`` / ``run_to_folder``)
and the run ends at the next plant step, its partial log, metrics and figures are written,
marked ``complete: false`` with ``stop_reason: "interrupted: SIGINT at t = ... s"``. A second
signal raises ``Interrupted`` at once (the user insists: the output folder is then kept as
``<output>.partial``). In ``raise`` mode the first signal raises ``Interrupted``, like Python's
KeyboardInterrupt but for SIGTERM too; a signal that arrives during an import, or while numba
or llvmlite run Python (compiling, loading or freeing the kernels' machine code), is raised
as soon as they are done (polled with ``SIGALRM``), and one raised where Python would ignore it
(a weakref callback) is raised again.

Sweep workers use the same class: each worker wraps its ``run_to_folder`` in
``StopOnSignal()`` and passes it as ``should_stop``.
"""

from __future__ import annotations

import signal
import sys
import threading
from types import FrameType

from dualarm_drake.base.exitcodes import for_signal, signal_name

SIGNALS = (signal.SIGINT, signal.SIGTERM)


RETRY_S = 0.02
"""How often a signal held back during an import checks whether the import is done [s]."""

_HOLD_IN = ("/numba/", "/llvmlite/")
"""Python code an exception must not be raised into: numba compiling or loading the kernels,
and llvmlite making or freeing LLVM objects (its ``close`` and ``__del__``, run by the
garbage collector anywhere). Raised there, an exception can skip a disposal half done, and
the object is freed twice later (a double free, a segfault at a signal's moment)."""


def _must_wait(frame: FrameType | None) -> bool:
    """Whether ``frame`` runs inside an import (Python's import machinery on its stack), or
    inside numba's or llvmlite's Python (``_HOLD_IN``): where a signal waits to be raised."""
    while frame is not None:
        name = frame.f_code.co_filename
        if name.startswith("<frozen importlib") or any(part in name for part in _HOLD_IN):
            return True
        frame = frame.f_back
    return False


class Interrupted(BaseException):  # noqa: N818 (like KeyboardInterrupt: not an error)
    """A signal that must stop the command now. A BaseException, so ``except Exception``
    blocks in run code do not swallow it.

    ``rows``: when a sweep (``app.runner.run_many``) was stopped, the summary rows it kept
    (finished runs, and the interrupted ones marked so); empty otherwise.
    """

    def __init__(self, signum: int, rows: list[dict] | None = None) -> None:
        super().__init__(f"interrupted by {signal_name(signum)}")
        self.signum = signum
        self.rows: list[dict] = list(rows or [])

    @property
    def exit_code(self) -> int:
        """130 for SIGINT, 143 for SIGTERM."""
        return for_signal(self.signum)


class StopOnSignal:
    """Context manager turning SIGINT/SIGTERM into a stop request (see the module doc).

    Calling the instance returns None until a signal arrived, then its name (``"SIGINT"``),
    which is what ``simulate``'s ``should_stop`` expects. Outside the main thread (where
    Python cannot install handlers) it installs nothing and never asks to stop.
    """

    def __init__(self, mode: str = "flag", signals: tuple[int, ...] = SIGNALS,
                 notice: bool | None = None) -> None:
        if mode not in ("flag", "raise"):
            raise ValueError(f"mode must be 'flag' or 'raise', got {mode!r}")
        self.mode = mode
        self.signals = signals
        self.signum: int | None = None
        # The "stopping..." line is for a person at a terminal; logs get the final line only.
        self._notice = sys.stderr.isatty() if notice is None else notice
        self._previous: dict[int, object] = {}
        self._pending: int | None = None  # a signal held back until an import is done
        self._previous_hook = None

    def __call__(self) -> str | None:
        return None if self.signum is None else signal_name(self.signum)

    @property
    def exit_code(self) -> int | None:
        """128 + the signal number once a signal arrived, else None."""
        return None if self.signum is None else for_signal(self.signum)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.mode == "raise" or self.signum is not None:
            self.signum = self.signum or signum
            if _must_wait(frame):
                # An exception raised inside an import that a C extension runs (pydrake's
                # module initialisation) comes out as "ImportError: initialization failed",
                # and Drake 1.58 prints its own traceback first: raise it once out of there.
                self._pending = signum
                self._retry_soon()
                return
            raise Interrupted(signum)
        self.signum = signum
        if self._notice:
            sys.stderr.write(f"\ndualarm: {signal_name(signum)}: stopping at the current step "
                             "and writing the partial result (again to stop at once)\n")
            sys.stderr.flush()

    def _retry_soon(self) -> None:
        if signal.SIGALRM not in self._previous:
            self._previous[signal.SIGALRM] = signal.signal(signal.SIGALRM, self._retry)
        signal.setitimer(signal.ITIMER_REAL, RETRY_S)

    def _retry(self, _signum: int, frame: FrameType | None) -> None:
        if self._pending is None:
            return
        if _must_wait(frame):
            self._retry_soon()
            return
        pending, self._pending = self._pending, None
        raise Interrupted(pending)

    def _unraisable(self, info) -> None:
        """An ``Interrupted`` raised where Python ignores exceptions (a weakref callback, a
        ``__del__``) is raised again as soon as possible, instead of being lost."""
        if isinstance(info.exc_value, Interrupted):
            self._pending = info.exc_value.signum
            self._retry_soon()
            return
        self._previous_hook(info)

    def __enter__(self) -> StopOnSignal:
        if threading.current_thread() is threading.main_thread():
            for s in self.signals:
                self._previous[s] = signal.signal(s, self._handle)
            self._previous_hook = sys.unraisablehook
            sys.unraisablehook = self._unraisable
        return self

    def __exit__(self, *exc) -> None:
        if signal.SIGALRM in self._previous:
            signal.setitimer(signal.ITIMER_REAL, 0)
        for s, old in self._previous.items():
            signal.signal(s, old)
        if self._previous_hook is not None:
            sys.unraisablehook = self._previous_hook
            self._previous_hook = None
        self._previous.clear()
        self._pending = None
