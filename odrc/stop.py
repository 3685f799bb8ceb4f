"""Signals that end a run: SIGINT and SIGTERM as a flag, or as exceptions.

Raising from a signal handler (what Ctrl-C does by default) can interrupt a log row half
written: the row is then counted but not in the file.  A loop that runs inside
:class:`StopRequest` instead finishes the step it is in, calls :meth:`StopRequest.check`,
and unwinds through :class:`Stopped` with every row complete.  Used by the runner and the
MAVLink bridge.  Loops that only wait (a sweep collecting results, the autopilot) can use
:func:`signals_raise` instead, which turns both signals into exceptions.  Outside the main
thread (where signals cannot be caught) both do nothing.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from typing import Iterator


class Stopped(Exception):
    """The run was stopped by SIGINT or SIGTERM (see :class:`StopRequest`)."""


class StopRequest:
    """Context manager: while active, SIGINT and SIGTERM only set :attr:`reason`.

    The previous handlers are restored on exit.
    """

    def __init__(self) -> None:
        self.reason: str | None = None
        self._previous: dict = {}

    def __enter__(self) -> "StopRequest":
        if threading.current_thread() is not threading.main_thread():
            return self

        def handler(signum, frame):
            self.reason = "Ctrl-C" if signum == signal.SIGINT else f"signal {signum}"

        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, handler)
        return self

    def __exit__(self, *exc) -> None:
        for sig, prev in self._previous.items():
            signal.signal(sig, prev)
        self._previous.clear()

    @property
    def requested(self) -> bool:
        return self.reason is not None

    def check(self) -> None:
        """Raise :class:`Stopped` if a stop was asked for."""
        if self.reason is not None:
            raise Stopped(self.reason)


class Terminated(Exception):
    """Raised by :func:`signals_raise` on SIGTERM, so that a loop unwinds as on Ctrl-C."""


@contextmanager
def signals_raise() -> Iterator[None]:
    """SIGTERM raises :class:`Terminated` and SIGINT ``KeyboardInterrupt`` for the duration.

    SIGINT raises even where it was ignored: a shell starts background jobs with SIGINT
    ignored, and ``kill -INT`` must still stop them cleanly.  Main thread only.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_term(signum, frame):
        raise Terminated(f"signal {signum}")

    previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, on_term),
                signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler)}
    try:
        yield
    finally:
        for sig, prev in previous.items():
            signal.signal(sig, prev)
