"""Stopping an rclpy executor leaves no never-awaited callback coroutine behind (no ROS graph:
rclpy's Task alone)."""

from __future__ import annotations

import gc
import warnings
from types import SimpleNamespace

from rclpy.task import Task

from retarget_ros.ros.executor_stop import close_unstarted_tasks


async def _callback_handler(x):
    return x


def _never_awaited_warnings(close: bool) -> list:
    tasks = [(Task(_callback_handler, (1,)), None, None) for _ in range(3)]
    done = Task(_callback_handler, (2,))
    done()  # a task that ran is left alone
    executor = SimpleNamespace(_tasks=tasks + [(done, None, None)])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if close:
            close_unstarted_tasks(executor)
        del tasks, executor
        gc.collect()
    return [w for w in caught if "never awaited" in str(w.message)]


def test_unstarted_callback_coroutines_are_closed_without_a_warning():
    assert len(_never_awaited_warnings(close=False)) == 3  # what the demo printed at its end
    assert _never_awaited_warnings(close=True) == []
