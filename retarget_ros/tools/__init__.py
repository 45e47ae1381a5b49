"""Stand-ins for the ros2cli tools that pip-installed ROS 2 lacks: ``topic`` and ``bag``.

Each tool module exposes ``add_parser(subparsers)``: it adds its command group to an argparse
subparsers object, every leaf sets ``func`` to a handler taking the parsed args and returning
an exit code (0 ok, 1 error, 130 interrupted). ``main(argv)`` here runs both groups without the
project CLI::

    python -m retarget_ros.tools.topic list -t
    python -m retarget_ros.tools.bag info my_bag

Helpers shared by the tools live here; rclpy is imported lazily so ``bag info`` stays fast.
Every ROS entry point calls :func:`retarget_ros.ros_env.apply_ros_environment` before
``rclpy.init`` (discovery range LOCALHOST, explicit domain id).
"""

from __future__ import annotations

import argparse
import functools
import importlib
import os
import signal
import sys
from collections.abc import Callable
from typing import Any

from retarget_ros.errors import InputError, RetargetError


def add_common_options(parser: argparse.ArgumentParser) -> None:
    """``--domain-id`` on a leaf parser. SUPPRESS as default, so a value given to the parent
    CLI (if it has the same option) is not overwritten by the subparser default."""
    parser.add_argument("--domain-id", type=int, default=argparse.SUPPRESS,
                        help="ROS domain id (default: $RETARGET_ROS_DOMAIN_ID or the project "
                             "default); discovery is always limited to localhost")


def add_group(subparsers, name: str, help_text: str, build) -> argparse.ArgumentParser:
    """A tool's command group under the project CLI: ``build(parser)`` adds its subcommands."""
    parser = subparsers.add_parser(name, help=help_text)
    build(parser)
    return parser


def run_group(prog: str, build, argv: list[str] | None = None) -> int:
    """A tool's command group on its own (``python -m retarget_ros.tools.NAME ...``)."""
    parser = argparse.ArgumentParser(prog=prog)
    build(parser)
    args = parser.parse_args(argv)
    return args.func(args)


def domain_id_of(args: argparse.Namespace) -> int | None:
    return getattr(args, "domain_id", None)


def tool_handler(fn: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """Wrap a handler: user errors -> message + exit 1; Ctrl-C -> exit 130; no tracebacks."""

    @functools.wraps(fn)
    def wrapper(args: argparse.Namespace) -> int:
        old_term = _sigterm_as_interrupt()
        try:
            return int(fn(args) or 0)
        except KeyboardInterrupt:
            return 130
        except RetargetError as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return 1
        except BrokenPipeError:  # e.g. `topic echo ... | head`
            try:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, sys.stdout.fileno())
            except OSError:
                pass
            return 0
        except Exception as exc:
            if type(exc).__name__ == "ExternalShutdownException":
                return 0
            raise
        finally:
            if old_term is not None:
                signal.signal(signal.SIGTERM, old_term)

    return wrapper


def _raise_interrupt(_signum, _frame):
    raise KeyboardInterrupt


def _sigterm_as_interrupt():
    """SIGTERM -> KeyboardInterrupt (so DDS participants leave the graph cleanly); returns the
    previous handler, or None when not installed (not the main thread / handler already set)."""
    try:
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            return signal.signal(signal.SIGTERM, _raise_interrupt)
    except ValueError:
        pass
    return None


class RosSession:
    """A private rclpy context + node + executor for a tool; a context manager.

    Applies the project ROS environment first. rclpy's own signal handlers are disabled, so
    Ctrl-C is an ordinary KeyboardInterrupt (or whatever handler the tool installs).
    """

    def __init__(self, name: str, domain_id: int | None = None, fast_executor: bool = False):
        from retarget_ros.ros_env import apply_ros_environment

        env = apply_ros_environment(domain_id)
        assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.domain_id = int(env["ROS_DOMAIN_ID"])
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        try:
            self.node = rclpy.create_node(f"{name}_{os.getpid()}", context=self.context,
                                          start_parameter_services=False)
            self.executor = None
            self.events_executor = False
            if fast_executor:  # C++ events executor (rclpy >= 7.1): several times faster
                try:
                    from rclpy.experimental import EventsExecutor

                    self.executor = EventsExecutor(context=self.context)
                    self.events_executor = True
                except ImportError:
                    pass
            if self.executor is None:
                self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
        except BaseException:
            self.context.try_shutdown()
            raise

    def spin_once(self, timeout_sec: float = 0.05) -> None:
        self.executor.spin_once(timeout_sec=timeout_sec)

    def spin_for(self, seconds: float) -> None:
        import time

        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=0.5)
        except Exception:
            pass
        try:
            self.node.destroy_node()
        except Exception:
            pass
        self.context.try_shutdown()

    def __enter__(self) -> RosSession:
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


def normalize_topic(topic: str) -> str:
    topic = topic.strip()
    return topic if topic.startswith("/") else "/" + topic


def import_message_class(msgtype: str) -> Any:
    """'pkg/msg/Name' (or 'pkg/Name') -> the generated rclpy class."""
    parts = msgtype.strip().split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise InputError(f"bad message type name {msgtype!r} (expected pkg/msg/Name)")
    pkg, kind, name = parts
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise InputError(f"message type {msgtype} is not available in this environment "
                         f"(is the {pkg} interface package built and installed?): {exc}") from None


def topic_types(node, topic: str) -> list[str]:
    for name, types in node.get_topic_names_and_types():
        if name == topic:
            return list(types)
    return []


def adapted_qos(publisher_infos, depth: int = 10, reliability: str | None = None,
                durability: str | None = None, keep_all: bool = False):
    """A subscription QoS compatible with every known publisher (like ros2cli):
    reliable only if all publishers are reliable, transient-local only if all are.
    ``keep_all``: KEEP_ALL history (a reliable reader then never overwrites unread samples)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    profiles = [info.qos_profile for info in publisher_infos]
    if reliability:
        rel = ReliabilityPolicy[reliability.upper()]
    elif profiles and all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles):
        rel = ReliabilityPolicy.RELIABLE
    elif profiles:
        rel = ReliabilityPolicy.BEST_EFFORT
    else:
        rel = ReliabilityPolicy.RELIABLE
    if durability:
        dur = DurabilityPolicy[durability.upper()]
    elif profiles and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles):
        dur = DurabilityPolicy.TRANSIENT_LOCAL
    else:
        dur = DurabilityPolicy.VOLATILE
    history = HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST
    return QoSProfile(history=history, depth=depth, reliability=rel, durability=dur)


def main(argv: list[str] | None = None) -> int:
    """Run ``topic`` / ``bag`` without the project CLI."""
    from retarget_ros.tools import bag, topic

    parser = argparse.ArgumentParser(prog="retarget-ros")
    sub = parser.add_subparsers(dest="command", required=True)
    topic.add_parser(sub)
    bag.add_parser(sub)
    args = parser.parse_args(argv)
    return args.func(args)
