"""Stopping an rclpy executor so that nothing is still running when its node is destroyed.

Destroying a node while a callback of it runs, or while another thread waits on its entities,
can crash the process (SIGSEGV; ros2/rclpy#663). rclpy 7.1's ``Executor.shutdown`` does not wait
for a MultiThreadedExecutor's callbacks in flight (it tests the flag it has just set), so the
pool is drained here before the caller destroys anything.
"""

from __future__ import annotations


def drain_callbacks(executor) -> None:
    """Wait until none of a MultiThreadedExecutor's callbacks is running (other executors run
    their callbacks in the spinning thread: nothing to wait for once spin has returned)."""
    from rclpy.executors import MultiThreadedExecutor

    if isinstance(executor, MultiThreadedExecutor):
        pool = getattr(executor, "_executor", None)  # its concurrent.futures pool (rclpy internals)
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)


def close_unstarted_tasks(executor) -> None:
    """Close the coroutines of the callbacks the executor had made ready but never ran (stopped
    first, or cancelled in the drain): each would otherwise warn "coroutine
    'Executor._make_handler.<locals>.handler' was never awaited" when collected, at the end of a
    demo for instance. rclpy internals (``_tasks``, ``Task._handler``), read defensively."""
    import inspect

    for entry in list(getattr(executor, "_tasks", ()) or ()):
        coro = getattr(entry[0], "_handler", None)
        if inspect.iscoroutine(coro) and inspect.getcoroutinestate(coro) == inspect.CORO_CREATED:
            coro.close()


def stop_executor(executor) -> None:
    """Shut ``executor`` down and wait until none of its callbacks is running.

    Call it from the thread that spun the executor, after spinning has returned (or after the
    spin thread has been joined)."""
    executor.shutdown()
    drain_callbacks(executor)
    close_unstarted_tasks(executor)
