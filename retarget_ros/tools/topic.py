"""``retarget-ros topic list|info|echo|hz``: ros2 topic stand-ins for any message type.

Usage::

    retarget-ros topic list [-t] [--spin-time S]
    retarget-ros topic info TOPIC [--timeout S]
    retarget-ros topic echo TOPIC [--once] [-n N] [--timeout S] [--field a.b.0.c]
                                  [--full-arrays] [--truncate-length N] [--type pkg/msg/Name]
                                  [--qos-reliability reliable|best_effort]
                                  [--qos-durability volatile|transient_local]
    retarget-ros topic hz TOPIC [--window N] [-n COUNT] [--timeout S]

All take ``--domain-id N``. Without the project CLI: ``python -m retarget_ros.tools.topic ...``.

``echo`` finds the type from the graph (waiting for a publisher up to ``--timeout``), imports
the generated class and subscribes with QoS adapted to the publishers (transient-local
publishers get a transient-local subscription, so latched messages arrive). Messages print as
YAML separated by ``---``; numeric arrays print on one line, truncated to
``--truncate-length`` items with a ``# N items`` comment unless ``--full-arrays``; NaN is
``.nan``. The output parses with ``yaml.safe_load_all``. :func:`message_to_yaml` is usable
from other code.
"""

from __future__ import annotations

import argparse
import array
import itertools
import json
import math
import re
import statistics
import sys
import time
from typing import Any

from retarget_ros.errors import InputError
from retarget_ros.tools import (add_group, run_group,
    RosSession,
    adapted_qos,
    add_common_options,
    domain_id_of,
    import_message_class,
    normalize_topic,
    tool_handler,
    topic_types,
)

DEFAULT_TRUNCATE = 16

# --------------------------------------------------------------------------------------------
# YAML rendering of rclpy messages
# --------------------------------------------------------------------------------------------

_PLAIN_RE = re.compile(r"[A-Za-z_/][A-Za-z0-9_ ./()+-]*")
_YAML_SPECIAL = {"true", "false", "yes", "no", "on", "off", "null", "~", "y", "n"}


def _is_message(value: Any) -> bool:
    return hasattr(type(value), "get_fields_and_field_types")


def _format_float(value: float) -> str:
    if math.isnan(value):
        return ".nan"
    if math.isinf(value):
        return ".inf" if value > 0 else "-.inf"
    text = repr(float(value))
    if "e" in text:
        mant, exp = text.split("e")
        if "." not in mant:
            mant += ".0"
        if exp[0] not in "+-":
            exp = "+" + exp
        text = f"{mant}e{exp}"
    return text


def _format_str(value: str) -> str:
    if value == "":
        return "''"
    if (_PLAIN_RE.fullmatch(value) and value.lower() not in _YAML_SPECIAL
            and value.strip() == value and not value.endswith(":")):
        return value
    return json.dumps(value, ensure_ascii=False)  # JSON strings are valid YAML


def format_scalar(value: Any) -> str:
    import numpy as np

    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return _format_float(float(value))
    if isinstance(value, str):
        return _format_str(value)
    if isinstance(value, (bytes, bytearray)):  # 'byte' fields are 1-byte bytes
        return str(value[0]) if len(value) == 1 else "[" + ", ".join(str(b) for b in value) + "]"
    return _format_str(str(value))


def _is_sequence(value: Any) -> bool:
    import numpy as np

    return isinstance(value, (list, tuple, array.array, np.ndarray, bytes, bytearray))


def _flow_numbers(values, truncate: int | None) -> str:
    items = list(values)
    n = len(items)
    if isinstance(values, (bytes, bytearray)):
        items = list(values)
    shown = items if truncate is None or n <= truncate else items[:truncate]
    body = ", ".join(format_scalar(v) for v in shown)
    if len(shown) < n:
        return f"[{body}, '...']  # {n} items"
    return f"[{body}]"


def _value_lines(name: str, value: Any, indent: int, truncate: int | None,
                 field_type: str = "") -> list[str]:
    pad = "  " * indent
    if _is_message(value):
        return [f"{pad}{name}:"] + _message_lines(value, indent + 1, truncate)
    scalar_field = field_type and "sequence<" not in field_type and "[" not in field_type
    if _is_sequence(value) and not scalar_field:
        if len(value) == 0:
            return [f"{pad}{name}: []"]
        first = value[0]
        if _is_message(first) or isinstance(first, str):
            return [f"{pad}{name}:"] + _sequence_lines(value, indent, truncate)
        return [f"{pad}{name}: {_flow_numbers(value, truncate)}"]
    return [f"{pad}{name}: {format_scalar(value)}"]


def _sequence_lines(values, indent: int, truncate: int | None) -> list[str]:
    pad = "  " * indent
    out: list[str] = []
    n = len(values)
    shown = values if truncate is None or n <= truncate else values[:truncate]
    for item in shown:
        if _is_message(item):
            lines = _message_lines(item, 0, truncate) or ["{}"]
            out.append(f"{pad}- {lines[0]}")
            out.extend(f"{pad}  {line}" for line in lines[1:])
        else:
            out.append(f"{pad}- {format_scalar(item)}")
    if len(shown) < n:
        out.append(f"{pad}- '...'  # {n} items")
    return out


def _message_lines(msg: Any, indent: int, truncate: int | None) -> list[str]:
    fields = type(msg).get_fields_and_field_types()
    if not fields:
        return []
    lines: list[str] = []
    for name, field_type in fields.items():
        lines.extend(_value_lines(name, getattr(msg, name), indent, truncate, field_type))
    return lines


def message_to_yaml(msg: Any, truncate: int | None = DEFAULT_TRUNCATE) -> str:
    """YAML text of an rclpy message (or a field value); ``truncate=None`` prints all items."""
    if _is_message(msg):
        lines = _message_lines(msg, 0, truncate)
        return "\n".join(lines) if lines else "{}"
    if _is_sequence(msg):
        if len(msg) and (_is_message(msg[0]) or isinstance(msg[0], str)):
            return "\n".join(_sequence_lines(msg, 0, truncate))
        return _flow_numbers(msg, truncate)
    return format_scalar(msg)


def get_field(msg: Any, path: str) -> Any:
    """'a.b.2.c' -> msg.a.b[2].c (numeric parts index sequences)."""
    value = msg
    for part in [p for p in re.split(r"[.\[\]]", path) if p]:
        if part.lstrip("-").isdigit() and _is_sequence(value):
            try:
                value = value[int(part)]
            except IndexError:
                raise InputError(f"field {path!r}: index {part} out of range "
                                 f"(length {len(value)})") from None
        elif _is_message(value) and part in type(value).get_fields_and_field_types():
            value = getattr(value, part)
        else:
            have = (", ".join(type(value).get_fields_and_field_types()) if _is_message(value)
                    else type(value).__name__)
            raise InputError(f"field {path!r}: no {part!r} (have: {have})")
    return value


# --------------------------------------------------------------------------------------------
# Graph helpers
# --------------------------------------------------------------------------------------------

def wait_for_publishers(session: RosSession, topic: str, timeout: float | None,
                        quiet: bool = False) -> list:
    """Spin until ``topic`` has a publisher; return its endpoint infos ([] on timeout)."""
    start = time.monotonic()
    said = False
    while True:
        infos = session.node.get_publishers_info_by_topic(topic)
        if infos:
            return infos
        if timeout is not None and time.monotonic() - start >= timeout:
            return []
        if not said and not quiet and time.monotonic() - start > 1.0:
            print(f"waiting for a publisher on {topic} ...", file=sys.stderr, flush=True)
            said = True
        session.spin_once(0.05)


def _single_type(infos, topic: str) -> str:
    types = sorted({info.topic_type for info in infos})
    if len(types) != 1:
        raise InputError(f"topic {topic} has several types: {', '.join(types)}; pass --type")
    return types[0]


# --------------------------------------------------------------------------------------------
# Handlers
# --------------------------------------------------------------------------------------------

@tool_handler
def cmd_list(args: argparse.Namespace) -> int:
    with RosSession("_retarget_topic_list", domain_id_of(args)) as ros:
        ros.spin_for(args.spin_time)
        topics = sorted(ros.node.get_topic_names_and_types())
    for name, types in topics:
        if args.show_types:
            print(f"{name} [{', '.join(types)}]")
        else:
            print(name)
    return 0


def _qos_lines(qos) -> list[str]:
    history = (f"{qos.history.name} ({qos.depth})" if qos.history.name == "KEEP_LAST"
               else qos.history.name)
    return [
        f"  Reliability: {qos.reliability.name}",
        f"  History (Depth): {history}",
        f"  Durability: {qos.durability.name}",
        f"  Lifespan: {qos.lifespan}",
        f"  Deadline: {qos.deadline}",
        f"  Liveliness: {qos.liveliness.name}",
        f"  Liveliness lease duration: {qos.liveliness_lease_duration}",
    ]


def _endpoint_lines(info) -> list[str]:
    ns = info.node_namespace
    full = (ns.rstrip("/") + "/" + info.node_name) if ns else info.node_name
    return [f"Node name: {info.node_name}", f"Node namespace: {ns}", f"Node: {full}",
            f"Topic type: {info.topic_type}", f"Endpoint type: {info.endpoint_type.name}",
            "QoS profile:"] + _qos_lines(info.qos_profile)


UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"  # what rclpy reports for an endpoint whose node is not known yet


@tool_handler
def cmd_info(args: argparse.Namespace) -> int:
    topic = normalize_topic(args.topic)
    with RosSession("_retarget_topic_info", domain_id_of(args)) as ros:
        start = time.monotonic()
        while not topic_types(ros.node, topic) and time.monotonic() - start < args.timeout:
            ros.spin_once(0.05)
        if not topic_types(ros.node, topic):
            raise InputError(f"topic {topic} not found within {args.timeout:g} s "
                             "(is its node running, on this domain id?)")
        ros.spin_for(args.spin_time)  # let the rest of the endpoints be discovered
        # an endpoint is discovered before its node's name (the participant's graph information
        # comes separately, later under load): wait for the names, within the timeout
        while True:
            pubs = ros.node.get_publishers_info_by_topic(topic)
            subs = ros.node.get_subscriptions_info_by_topic(topic)
            named = all(i.node_name != UNKNOWN_NODE_NAME for i in (*pubs, *subs))
            if named or time.monotonic() - start >= args.timeout:
                break
            ros.spin_once(0.05)
        types = topic_types(ros.node, topic)
    print(f"Type: {', '.join(types)}")
    print(f"Publisher count: {len(pubs)}")
    for info in pubs:
        print()
        print("\n".join(_endpoint_lines(info)))
    print()
    print(f"Subscription count: {len(subs)}")
    for info in subs:
        print()
        print("\n".join(_endpoint_lines(info)))
    return 0


@tool_handler
def cmd_echo(args: argparse.Namespace) -> int:
    topic = normalize_topic(args.topic)
    limit = 1 if args.once else args.count
    truncate = None if args.full_arrays else args.truncate_length
    with RosSession("_retarget_topic_echo", domain_id_of(args)) as ros:
        start = time.monotonic()
        infos = wait_for_publishers(ros, topic, args.timeout if not args.type else 0.0,
                                    quiet=bool(args.type))
        if args.type:
            msgtype = args.type
        elif infos:
            msgtype = _single_type(infos, topic)
        else:
            raise InputError(f"no publisher on {topic} within {args.timeout:g} s, so its type "
                             "is unknown (pass --type, check the domain id)")
        cls = import_message_class(msgtype)
        qos = adapted_qos(infos, depth=args.qos_depth, reliability=args.qos_reliability,
                          durability=args.qos_durability)
        received: list[Any] = []

        def on_msg(msg):
            received.append(msg)

        ros.node.create_subscription(cls, topic, on_msg, qos)
        printed = 0
        while limit is None or printed < limit:
            if received:
                msg = received.pop(0)
                value = get_field(msg, args.field) if args.field else msg
                sys.stdout.write(message_to_yaml(value, truncate) + "\n---\n")
                sys.stdout.flush()
                printed += 1
                continue
            if (args.timeout is not None and printed == 0
                    and time.monotonic() - start > args.timeout):
                raise InputError(f"no message on {topic} within {args.timeout:g} s")
            ros.spin_once(0.05)
    return 0


def _rate_stats(stamps: list[float]) -> tuple[float, float, float, float] | None:
    if len(stamps) < 2:
        return None
    periods = [b - a for a, b in itertools.pairwise(stamps)]
    mean = sum(periods) / len(periods)
    std = statistics.pstdev(periods) if len(periods) > 1 else 0.0
    return (1.0 / mean if mean > 0 else float("inf")), min(periods), max(periods), std


def format_rate(stamps: list[float]) -> str:
    stats = _rate_stats(stamps)
    if stats is None:
        return "no new messages"
    rate, lo, hi, std = stats
    return (f"average rate: {rate:.3f}\n"
            f"\tmin: {lo:.3f}s max: {hi:.3f}s std dev: {std:.5f}s window: {len(stamps)}")


@tool_handler
def cmd_hz(args: argparse.Namespace) -> int:
    topic = normalize_topic(args.topic)
    with RosSession("_retarget_topic_hz", domain_id_of(args)) as ros:
        infos = wait_for_publishers(ros, topic, args.timeout)
        if not infos:
            raise InputError(f"no publisher on {topic} within {args.timeout:g} s")
        cls = import_message_class(_single_type(infos, topic))
        stamps: list[float] = []
        total = [0]

        def on_raw(_data, info):
            stamp = info.get("received_timestamp") or time.time_ns()
            stamps.append(stamp * 1e-9)
            if len(stamps) > args.window:
                del stamps[0]
            total[0] += 1

        ros.node.create_subscription(cls, topic, on_raw, adapted_qos(infos, depth=100),
                                     raw=True)
        next_print = time.monotonic() + 1.0
        try:
            while args.count is None or total[0] < args.count:
                ros.spin_once(0.05)
                if time.monotonic() >= next_print:
                    print(format_rate(stamps), flush=True)
                    next_print += 1.0
        except KeyboardInterrupt:
            print(format_rate(stamps), flush=True)
            return 130
        print(format_rate(stamps), flush=True)
    return 0


# --------------------------------------------------------------------------------------------
# argparse
# --------------------------------------------------------------------------------------------

def _positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError("must be > 0")
    return value


def build(parser: argparse.ArgumentParser) -> None:
    """Add the list/info/echo/hz subcommands to ``parser``."""
    sub = parser.add_subparsers(dest="topic_command", metavar="{list,info,echo,hz}")
    parser.set_defaults(func=lambda _args: (parser.print_help(), 2)[1])

    p = sub.add_parser("list", help="list the topics of the graph")
    p.add_argument("-t", "--show-types", action="store_true", help="also print each type")
    p.add_argument("--spin-time", type=float, default=1.0,
                   help="seconds to wait for discovery (default 1.0)")
    add_common_options(p)
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("info", help="type, publishers and subscribers (with QoS) of a topic")
    p.add_argument("topic")
    p.add_argument("--timeout", type=float, default=5.0,
                   help="seconds to wait for the topic to appear (default 5)")
    p.add_argument("--spin-time", type=float, default=0.5,
                   help="extra discovery time once the topic is seen (default 0.5)")
    add_common_options(p)
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("echo", help="print messages of a topic as YAML")
    p.add_argument("topic")
    p.add_argument("--once", action="store_true", help="print one message and exit")
    p.add_argument("-n", "--count", type=_positive_int, default=None,
                   help="print N messages and exit")
    p.add_argument("--timeout", type=float, default=None,
                   help="fail if no publisher / no message within S seconds (default: wait)")
    p.add_argument("--field", default=None, help="print only this field, e.g. header.stamp "
                   "or points.0.x")
    p.add_argument("--full-arrays", action="store_true", help="never truncate arrays")
    p.add_argument("--truncate-length", type=_positive_int, default=DEFAULT_TRUNCATE,
                   help=f"items shown per array (default {DEFAULT_TRUNCATE})")
    p.add_argument("--type", default=None, help="message type (skip the graph lookup)")
    p.add_argument("--qos-reliability", choices=["reliable", "best_effort"], default=None)
    p.add_argument("--qos-durability", choices=["volatile", "transient_local"], default=None)
    p.add_argument("--qos-depth", type=_positive_int, default=10)
    add_common_options(p)
    p.set_defaults(func=cmd_echo)

    p = sub.add_parser("hz", help="print the receive rate of a topic")
    p.add_argument("topic")
    p.add_argument("--window", type=_positive_int, default=10000,
                   help="number of messages in the statistics window (default 10000)")
    p.add_argument("-n", "--count", type=_positive_int, default=None,
                   help="stop after COUNT messages and print the final statistics")
    p.add_argument("--timeout", type=float, default=None,
                   help="fail if no publisher within S seconds (default: wait)")
    add_common_options(p)
    p.set_defaults(func=cmd_hz)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``topic`` command group to an argparse subparsers object."""
    return add_group(subparsers, "topic", "inspect topics (list, info, echo, hz)", build)


def main(argv: list[str] | None = None) -> int:
    return run_group("retarget-ros topic", build, argv)


if __name__ == "__main__":
    sys.exit(main())
