"""Run one independent piece of a conversion on the machine's second core, with the same result.

``beside(fn, *args)`` starts ``fn(*args)`` in a forked child and returns a :class:`Beside`
whose ``result()`` is what ``fn`` returned (or raises what it raised). The child is a copy of
the process at the call, so ``fn`` sees exactly the objects the caller has (no pickling of
inputs, no reload of robot models) and computes exactly what the parent would: the conversion's
output does not depend on whether the second core is used (test_second_core checks it bitwise).
Only the result travels back, pickled through a pipe (0.6 MB for a 9 s dynamic mapping, ~10 ms
with the fork).

The fork is taken only where it is safe and worth it, else ``fn`` runs in the caller when
``result()`` is asked for (the same result, serially):

* a Unix fork exists and the machine has at least 2 CPUs;
* the process is plain: one Python thread, rclpy not initialised (a node's executor and DDS
  threads may hold locks a forked child would wait on forever), not itself a worker of a process pool
  (``retarget-ros convert --jobs`` already fills the cores);
* ``RETARGET_ROS_SECOND_CORE=0`` is not set (and the caller's ``enabled`` flag is true).

A child that dies without a result (killed, out of memory, an unpicklable result) is not lost
work: ``result()`` then runs ``fn`` in the caller and says so on stderr. A child is never left
behind: ``cancel()`` (or the caller being interrupted in ``result()``, or an exception leaving a
``with beside(...) as job:`` block) kills and reaps it.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import threading
from typing import Any, Callable

ENV_SWITCH = "RETARGET_ROS_SECOND_CORE"


def available() -> bool:
    """Whether ``beside`` would fork here and now (module doc)."""
    if os.environ.get(ENV_SWITCH, "1").strip() in ("0", "false", "off", "no"):
        return False
    if not hasattr(os, "fork") or (os.cpu_count() or 1) < 2:
        return False
    if threading.active_count() != 1:
        return False
    rclpy = sys.modules.get("rclpy")  # imported is harmless (bag reading); initialised starts DDS threads
    if rclpy is not None and getattr(rclpy, "ok", lambda: True)():
        return False
    import multiprocessing

    return multiprocessing.parent_process() is None


class Beside:
    """A piece of work started by :func:`beside`: in a child process, or deferred to the caller."""

    def __init__(self, fn: Callable[..., Any], args: tuple, kwargs: dict, fork: bool):
        self._fn, self._args, self._kwargs = fn, args, kwargs
        self._pid = None
        self._reaped = False
        self._read_fd = None
        self._done = False
        self._value: Any = None
        if fork:
            self._start()

    @property
    def forked(self) -> bool:
        """True while the work runs (or ran) in a child process."""
        return self._pid is not None

    def _start(self) -> None:
        read_fd, write_fd = os.pipe()
        sys.stdout.flush()  # a child's exit must not write the parent's buffered output twice
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child: compute, send, leave without running the parent's exit handlers
            os.close(read_fd)
            code = 0
            try:
                signal.signal(signal.SIGINT, signal.SIG_DFL)  # the parent handles Ctrl-C; the child just stops
                try:
                    payload = pickle.dumps((True, self._fn(*self._args, **self._kwargs)), pickle.HIGHEST_PROTOCOL)
                except Exception as exc:  # noqa: BLE001 -- sent to the parent, raised there
                    try:
                        payload = pickle.dumps((False, exc), pickle.HIGHEST_PROTOCOL)
                    except Exception:  # noqa: BLE001 -- an unpicklable exception: its text
                        payload = pickle.dumps((False, RuntimeError(f"{type(exc).__name__}: {exc}")))
                view = memoryview(payload)
                while view:
                    view = view[os.write(write_fd, view):]
            except BaseException:  # noqa: BLE001 -- nothing may escape a forked child
                code = 1
            finally:
                for stream in (sys.stdout, sys.stderr):  # what fn printed (the parent's was flushed)
                    try:
                        stream.flush()
                    except BaseException:  # noqa: BLE001
                        pass
                os._exit(code)
        os.close(write_fd)
        self._pid, self._read_fd = pid, read_fd

    def result(self) -> Any:
        """``fn``'s return value (raises its exception); waits for the child if there is one."""
        if self._done:
            return self._value
        if self._pid is not None:
            ok, value = self._collect()
            if ok is None:  # the child died without an answer: the work is done here instead
                print(f"second_core: the child computing {getattr(self._fn, '__qualname__', self._fn)} "
                      f"ended without a result ({value}); computing it in this process", file=sys.stderr)
                value = self._fn(*self._args, **self._kwargs)
            elif not ok:
                self._finish(None)
                raise value
        else:
            value = self._fn(*self._args, **self._kwargs)
        self._finish(value)
        return value

    def _collect(self) -> tuple[bool | None, Any]:
        chunks = []
        try:
            with os.fdopen(self._read_fd, "rb") as pipe:
                self._read_fd = None
                while chunk := pipe.read(1 << 20):
                    chunks.append(chunk)
        except BaseException:
            self.cancel()
            raise
        _, status = os.waitpid(self._pid, 0)
        self._reaped = True
        try:
            return pickle.loads(b"".join(chunks))
        except Exception as exc:  # noqa: BLE001 -- a truncated answer: the child died mid-write
            how = (f"signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status) else f"exit status {os.WEXITSTATUS(status)}")
            return None, f"{how}; {type(exc).__name__}"

    def _finish(self, value: Any) -> None:
        self._done, self._value = True, value
        self._fn = self._args = self._kwargs = None

    def cancel(self) -> None:
        """Drop the work: kill and reap the child if it still runs (nothing is computed here)."""
        if self._read_fd is not None:
            os.close(self._read_fd)
            self._read_fd = None
        if self._pid is not None and not self._reaped:
            try:
                os.kill(self._pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.waitpid(self._pid, 0)
            self._reaped = True
        self._finish(None)

    def __enter__(self) -> "Beside":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # the caller's own work failed: its traceback would keep this object (and a child blocked
        # on a full pipe) alive, so the child goes now
        if exc_type is not None and not self._done:
            self.cancel()

    def __del__(self):  # a Beside dropped unasked must not leave a zombie
        if self._pid is not None and not self._reaped:
            try:
                self.cancel()
            except Exception:  # noqa: BLE001 -- interpreter shutdown
                pass


def beside(fn: Callable[..., Any], *args, enabled: bool = True, **kwargs) -> Beside:
    """Start ``fn(*args, **kwargs)`` on the second core if :func:`available` (and ``enabled``),
    else defer it to ``result()``; see the module doc."""
    return Beside(fn, args, kwargs, fork=enabled and available())
