"""The orchestrator's stop request: SIGTERM is honoured at a wait, never raised mid-statement, and a
stop that hangs anyway ends the process with every thread's stack. No ROS: plain subprocesses."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import pytest


def _start(body: str, watchdog_s: float | None = None) -> subprocess.Popen:
    # everything the signal may meet is set before "ready"
    watchdog = "" if watchdog_s is None else f"stop_request.STOP_WATCHDOG_S = {watchdog_s!r}"
    script = textwrap.dedent(f"""
        import sys, threading
        from retarget_ros import stop_request
        {watchdog}
        stop_request.install()
        print("ready", flush=True)
    """) + textwrap.dedent(body)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    _started.append(proc)
    first = proc.stdout.readline().strip()
    assert first == "ready", first
    return proc


_started: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _no_process_left():
    """A failed assertion must not leave a stuck child behind (one that never got its signal)."""
    yield
    while _started:
        proc = _started.pop()
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


def test_sigterm_is_raised_at_the_next_wait_and_not_inside_other_code():
    # The busy loop would be interrupted mid-iteration by a raising handler; here it runs to its
    # end and the request surfaces at the wait that follows.
    proc = _start("""
        import time
        t = time.monotonic()
        n = 0
        while time.monotonic() - t < 1.0:
            n += 1
        print("busy loop finished", flush=True)
        try:
            stop_request.wait_event(threading.Event(), timeout_s=60)
        except stop_request.StopRequested:
            print("stop seen at the wait", flush=True)
            sys.exit(130)
    """)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 130, out
    assert out.splitlines() == ["busy loop finished", "stop seen at the wait"], out


def test_a_stop_that_hangs_ends_with_the_stacks_after_the_watchdog():
    proc = _start("""
        def stuck_forever():
            threading.Event().wait()  # a wait that never looks at the stop request
        stuck_forever()
    """, watchdog_s=0.5)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 1, out
    assert "stuck_forever" in out and "most recent call first" in out, out


def test_a_second_signal_does_not_restart_the_watchdog_or_raise():
    proc = _start("""
        import os, signal, time
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.2)
        print("requested", stop_request.requested(), flush=True)
        try:
            stop_request.pause(10)
        except KeyboardInterrupt as exc:  # StopRequested is a KeyboardInterrupt
            print(type(exc).__name__, flush=True)
    """)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    assert out.splitlines()[-2:] == ["requested True", "StopRequested"], out
