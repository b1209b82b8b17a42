"""Signals as deferred interrupts: Ctrl-C, SIGTERM and SIGHUP stop a run between two blocks.

A signal that arrives while a :func:`deferred_signals` block is active is noted, not raised where
it lands (inside a sink's send, a Pinocchio call or an allocation); the loop calls
:meth:`PendingSignal.check` at its safe points (after set-up, after every block), which raises
:class:`Interrupted`. Everything handed to the sinks before is then complete and the result agrees
with them. A second signal of the same block raises at once (the user insists).

``run`` defers SIGINT by itself when Python's default handler is installed; the CLI defers SIGINT,
SIGTERM and SIGHUP for the whole command, so its outputs are written whatever the signal.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from types import FrameType
from typing import Any

#: The signals the CLI handles like Ctrl-C.
TERMINATING: tuple[int, ...] = tuple(
    s for s in (signal.SIGINT, getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None)) if s is not None
)


class Interrupted(KeyboardInterrupt):
    """A run (or command) stopped by a signal; :attr:`signum` says which one.

    A subclass of KeyboardInterrupt, so code that handles Ctrl-C handles every signal alike.
    """

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        super().__init__(f"interrupted by {signal_name(signum)}")

    @property
    def exit_code(self) -> int:
        """The shell's code for a process ended by this signal: 128 + signal number."""
        return 128 + self.signum


def signal_name(signum: int) -> str:
    """``SIGTERM`` for 15, and so on."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class PendingSignal:
    """The handler of a deferral: notes the first signal, raises on the second."""

    def __init__(self) -> None:
        self.signum: int | None = None
        #: Whether a second signal raises at once (``False`` while outputs are being written).
        self.insist = True

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is not None and self.insist:
            raise Interrupted(signum)
        self.signum = signum

    def check(self) -> None:
        """Raise :class:`Interrupted` if a signal came since the last check."""
        if self.signum is not None:
            signum, self.signum = self.signum, None
            raise Interrupted(signum)


class _NoDeferral(PendingSignal):
    """Outside the main thread signals cannot be handled here: nothing is ever pending."""

    def __call__(self, signum: int, frame: FrameType | None) -> None:  # pragma: no cover
        raise Interrupted(signum)


@contextmanager
def deferred_signals(signals: Sequence[int] | None = None) -> Iterator[PendingSignal]:
    """Defer ``signals`` (default: SIGINT when Python's default handler is in place) for the block.

    Nested deferrals share the outer one's handler. The previous handlers come back on exit; a
    signal still pending then is raised as :class:`Interrupted` (unless the block raised already).
    """
    current = signal.getsignal(signal.SIGINT) if threading.current_thread() is threading.main_thread() else None
    if isinstance(current, PendingSignal):  # an outer deferral (the CLI's) is active
        yield current
        return
    if threading.current_thread() is not threading.main_thread():
        yield _NoDeferral()
        return
    if signals is None:
        signals = [signal.SIGINT] if current is signal.default_int_handler else []
    pending = PendingSignal()
    previous: dict[int, Any] = {}

    def restore() -> None:
        for s, handler in previous.items():
            signal.signal(s, handler)

    try:
        for s in signals:
            previous[s] = signal.signal(s, pending)
        yield pending
    except BaseException:
        restore()
        raise
    restore()
    pending.check()  # a signal still pending is raised now, by the handlers it was meant for
