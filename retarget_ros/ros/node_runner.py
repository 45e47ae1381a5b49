"""One way to run a node: project ROS environment, spin, clean shutdown on Ctrl-C or SIGTERM."""

from __future__ import annotations

import faulthandler
import signal
import sys
import threading

from ..errors import RetargetError
from ..ros_env import apply_ros_environment
from .executor_stop import drain_callbacks

# Shorter than the orchestrator's stop grace (5 s), so a hung stop is named by the node's own stack.
SHUTDOWN_WATCHDOG_S = 4.0


def run_node(node_factory, args=None, executor_threads: int = 1) -> int:
    apply_ros_environment()
    # The orchestrator sends SIGUSR1 to a node that outlives its stop grace: every thread's stack
    # then lands in the node's log, naming where the stop hangs.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    # Python-level SIGINT/SIGTERM handlers that only record the request, installed before rclpy.init
    # so rclpy's handlers chain to them: rclpy still shuts the context down (spin ends with
    # ExternalShutdownException), but no KeyboardInterrupt can land later in the middle of close().
    # They also arm a watchdog: a stop that has not finished within SHUTDOWN_WATCHDOG_S dumps every
    # thread's stack to the log and exits, so no node outlives a dead orchestrator (PDEATHSIG
    # sends SIGTERM) or hangs in its stop (seen rarely under load; where, the stack will say).
    # The handler also shuts the context down itself: once in a few dozen stops under load, rclpy's
    # own handler woke the executor but left the context running, and spin went back to waiting
    # (the watchdog's stack showed it in wait_for_ready_callbacks).
    stop_requested = []

    def on_stop_signal(signum, frame):
        first = not stop_requested
        stop_requested.append(signum)
        faulthandler.dump_traceback_later(SHUTDOWN_WATCHDOG_S, exit=True)
        rclpy_module = sys.modules.get("rclpy")
        if first and rclpy_module is not None:
            # from another thread: this handler may run while the main thread holds rclpy's
            # (non-reentrant) context locks
            threading.Thread(target=rclpy_module.try_shutdown, daemon=True, name="stop-signal").start()

    signal.signal(signal.SIGINT, on_stop_signal)
    signal.signal(signal.SIGTERM, on_stop_signal)
    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor

    rclpy.init(args=args if args is not None else sys.argv)
    if stop_requested:  # stopped before rclpy's handler was in place: nothing will shut the context
        rclpy.try_shutdown()
        return 0

    def stopping() -> bool:  # a stop arrived: the signal is recorded, or rclpy shut the context already
        return bool(stop_requested) or not rclpy.ok()

    node = executor = None
    try:
        try:
            node = node_factory()
        except (RetargetError, ValueError, OSError) as exc:  # bad parameters or input: one line, no traceback
            if stopping():
                return 0
            print(f"error: {exc}", file=sys.stderr)
            return 2
        executor = MultiThreadedExecutor(executor_threads) if executor_threads > 1 else SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except ExternalShutdownException:  # the SIGINT handler above means no KeyboardInterrupt
        pass
    except Exception:
        # a stop while constructing or spinning: the shut-down context refuses new entities and
        # wait sets (RCLError "context is not valid") -- a clean stop, not a crash
        if not stopping():
            raise
    finally:
        if executor is not None:
            # no callback may still run when the node is destroyed. Not executor.shutdown(): not
            # needed once spin has returned, and it destroys the executor's guard conditions right
            # after rclpy's signal handler fired, a path the nodes never took before
            drain_callbacks(executor)
        if node is not None:
            close = getattr(node, "close", None)
            if close:
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return 0
