"""SIGTERM handled as Ctrl-C: a command stopped by ``kill`` (a batch system, a supervisor)
cleans up as an interrupted one does instead of dying mid-write or leaving workers behind."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the main thread is, so that the command ends as on Ctrl-C."""


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Turn the first SIGTERM into ``Terminated``; further ones are ignored while the
    command cleans up (closing a trial file, stopping the arm or the workers), which they
    would cut."""

    def handler(signum: int, frame: object) -> None:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise Terminated("SIGTERM: asked to stop")

    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may set handlers (the command called from a thread)
        return
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
