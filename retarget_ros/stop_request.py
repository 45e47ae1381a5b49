"""A stop request (SIGINT/SIGTERM) for the orchestrating processes, honoured where they wait.

A signal handler that raises KeyboardInterrupt makes it land wherever the main thread happens to
be, including inside a lock it shares with a probe's spinning executor thread (rclpy futures,
entity handles). Once, in CI, the orchestrator then could not close its probe and never stopped
the graph (stuck for 300 s after SIGTERM). Here the handler only records the request, and arms a
watchdog; the main thread raises ``StopRequested`` itself at the points where it waits, where it
holds nothing."""

from __future__ import annotations

import faulthandler
import signal
import sys
import threading
import time

# Long enough for an orderly stop of every node (Graph.stop escalates to SIGKILL within 7.5 s);
# past it the stacks of every thread go to stderr and the process exits (its nodes follow it
# through PDEATHSIG), so a stop can never hang.
STOP_WATCHDOG_S = 30.0

# A plain flag: the handler runs between two bytecodes of the main thread, possibly while that
# thread holds an Event's internal lock, so setting an Event there could deadlock.
_requested = False


class StopRequested(KeyboardInterrupt):
    """Raised by the orchestrator's own waits after SIGINT/SIGTERM (a KeyboardInterrupt, so the
    usual Ctrl-C handling applies)."""


def _on_stop_signal(signum, _frame) -> None:
    global _requested
    if not _requested:
        _requested = True
        faulthandler.dump_traceback_later(STOP_WATCHDOG_S, exit=True, file=sys.stderr)


def install() -> None:
    """Make SIGINT and SIGTERM stop requests."""
    signal.signal(signal.SIGINT, _on_stop_signal)
    signal.signal(signal.SIGTERM, _on_stop_signal)


def requested() -> bool:
    return _requested


def raise_if_requested() -> None:
    if _requested:
        raise StopRequested("stop requested by signal")


def wait_event(event: threading.Event, timeout_s: float | None, slice_s: float = 0.1) -> bool:
    """``event.wait(timeout_s)`` that raises StopRequested within ``slice_s`` of a stop request."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while True:
        raise_if_requested()
        remaining = None if deadline is None else deadline - time.monotonic()
        if remaining is not None and remaining <= 0:
            return event.is_set()
        if event.wait(slice_s if remaining is None else min(slice_s, remaining)):
            return True


def pause(seconds: float) -> None:
    """Wait ``seconds``, or less if a stop is requested meanwhile (then raise StopRequested)."""
    wait_event(threading.Event(), seconds)
