"""``retarget-ros bag info|play|record``: rosbag2 stand-ins built on rosbags and raw rclpy I/O.

Usage::

    retarget-ros bag info BAG [--yaml] [--no-scan]
    retarget-ros bag play BAG [--rate X] [--loop] [--topics T ...] [--clock [HZ]]
                              [--start-offset S] [--qos-depth N] [--delay S]
                              [--wait-for-subscribers [S]] [--quiet]
    retarget-ros bag record -o OUT (-a | TOPIC ...) [--storage mcap|sqlite3] [--duration S]
                              [--exclude REGEX] [--include-hidden] [--qos-depth N] [--keep-all]
                              [--metadata KEY=VALUE ...] [--python-executor]

All take ``--domain-id N``. Without the project CLI: ``python -m retarget_ros.tools.bag ...``.

play
    Publishes the stored CDR bytes with ``Publisher.publish(bytes)`` (no conversion), paced by
    the bag timestamps divided by ``--rate``. Publishers are reliable, keep-last
    ``--qos-depth`` (default 1000); a topic recorded from transient-local publishers is
    replayed transient-local. ``--clock`` publishes /clock (rosgraph_msgs/Clock) from bag time
    at 100 Hz (or the given rate). ``--wait-for-subscribers`` waits (default up to 10 s) until
    every publisher is matched before the first message, so nothing is lost to discovery.
    Before exiting it waits until reliable subscribers acknowledged everything.
record
    Raw subscriptions feed :class:`retarget_ros.bagio.BagWriter`; timestamps are receive times
    (ns, system clock). Subscriptions adapt to the publishers' QoS (reliable if all are,
    transient-local if all are), keep-last ``--qos-depth`` (1000). The CLI spins rclpy's C++
    EventsExecutor (10k msg/s recorded without loss here, against about 3k/s with the Python
    executor). With ``-a`` every topic that appears is recorded (hidden ones, with a
    name part starting with '_', only with ``--include-hidden``). SIGINT / SIGTERM /
    ``--duration`` stop it; the bag is always closed so it is readable; counts per topic are
    printed at the end (``Recorded N messages`` then one ``  /topic: N`` line per topic).

Library use (e.g. the orchestrator recording a whole running graph)::

    from retarget_ros.bagio import BagWriter
    from retarget_ros.tools.bag import record_topics

    with BagWriter(out_dir, metadata={"source_file": clip}) as writer:
        recorder = record_topics(node, writer)          # all topics; or a list of names
        ... spin the node's executor as usual ...
        recorder.stop()                                  # before the writer closes
    print(recorder.counts)

``record_topics`` only adds a discovery timer and subscriptions (in their own callback group)
to ``node``; the caller spins it with any executor (the writer is thread-safe). With rclpy's
experimental EventsExecutor pass ``use_message_info=False`` (its message-info callbacks fail in
rclpy 7.1); timestamps are then taken in the callback instead of at reception.
"""

from __future__ import annotations

import argparse
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import yaml

from retarget_ros import bagio
from retarget_ros.errors import InputError
from retarget_ros.tools import (add_group, run_group,
    RosSession,
    adapted_qos,
    add_common_options,
    domain_id_of,
    import_message_class,
    normalize_topic,
    tool_handler,
)

# --------------------------------------------------------------------------------------------
# Recording (library)
# --------------------------------------------------------------------------------------------


def _hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/") if part)


class TopicRecorder:
    """Subscribes (raw) to topics as they appear on the graph and writes them to a BagWriter.

    Create it with :func:`record_topics`. ``topics=None`` means every (non-hidden) topic.
    ``poll()`` runs one discovery pass (also done by a timer every ``poll_period`` s).
    """

    def __init__(self, node, writer: bagio.BagWriter, topics: Iterable[str] | None = None, *,
                 exclude: str | None = None, include_hidden: bool = False,
                 qos_depth: int = 1000, keep_all: bool = False, poll_period: float = 0.25,
                 use_message_info: bool = True,
                 on_subscribe: Callable[[str, str], None] | None = None,
                 log: Callable[[str], None] | None = None):
        self.node = node
        self.writer = writer
        self.all_topics = topics is None
        self.wanted = None if topics is None else [normalize_topic(t) for t in topics]
        self.exclude = re.compile(exclude) if exclude else None
        self.include_hidden = include_hidden
        self.qos_depth = qos_depth
        self.keep_all = keep_all
        self.use_message_info = use_message_info
        self.on_subscribe = on_subscribe
        self.log = log or (lambda text: node.get_logger().warning(text))
        self.subscribed: dict[str, str] = {}
        self._warned: set[str] = set()
        self._poll_lock = threading.Lock()
        self._write_lock = threading.Lock()
        self._stopped = False
        self.last_message_time = time.monotonic()
        # Own callback group: ordered among themselves, independent of the node's other callbacks.
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

        self._group = MutuallyExclusiveCallbackGroup()
        self.poll()
        self._timer = node.create_timer(poll_period, self.poll, callback_group=self._group)

    @property
    def counts(self) -> dict[str, int]:
        return self.writer.counts

    @property
    def missing(self) -> list[str]:
        """Requested topics not seen yet."""
        return [t for t in (self.wanted or []) if t not in self.subscribed]

    def _want(self, topic: str) -> bool:
        if self.wanted is not None:
            return topic in self.wanted
        if _hidden(topic) and not self.include_hidden:
            return False
        return not (self.exclude and self.exclude.search(topic))

    def poll(self) -> None:
        """One discovery pass (thread-safe: the timer and a caller may both run it)."""
        with self._poll_lock:
            if not self._stopped:
                self._poll()

    def _poll(self) -> None:
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscribed or not self._want(topic):
                continue
            infos = self.node.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # only subscribers so far: wait for a publisher (and its QoS)
            if len(types) != 1:
                self._warn_once(topic, f"not recording {topic}: several types {types}")
                continue
            self._subscribe(topic, types[0], infos)

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.log(text)

    def _subscribe(self, topic: str, msgtype: str, infos) -> None:
        try:
            cls = import_message_class(msgtype)
            self.writer.add_topic(topic, msgtype, [i.qos_profile for i in infos])
        except InputError as exc:
            self._warn_once(topic, f"not recording {topic}: {exc}")
            return
        qos = adapted_qos(infos, depth=self.qos_depth, keep_all=self.keep_all)
        writer = self.writer

        def store(stamp: int, data: bytes, _topic=topic) -> None:
            with self._write_lock:
                if self._stopped:
                    return
                try:
                    writer.write(_topic, stamp, data)
                except InputError:  # the writer was closed while this callback was queued
                    return
            self.last_message_time = time.monotonic()

        def on_raw_info(data, info):
            store(info.get("received_timestamp") or time.time_ns(), data)

        def on_raw(data):
            store(time.time_ns(), data)

        callback = on_raw_info if self.use_message_info else on_raw
        self.node.create_subscription(cls, topic, callback, qos, raw=True, callback_group=self._group)
        self.subscribed[topic] = msgtype
        if self.on_subscribe:
            self.on_subscribe(topic, msgtype)

    def stop(self) -> None:
        """Stop recording: once this returns nothing more is written, so the writer may close.

        The subscriptions stay until their node is destroyed: destroying them here, while another
        thread may be spinning the node, could crash the process (ros2/rclpy#255)."""
        with self._write_lock, self._poll_lock:
            self._stopped = True


def record_topics(node, writer: bagio.BagWriter, topics: Iterable[str] | None = None,
                  **options) -> TopicRecorder:
    """Record ``topics`` (None = every topic of the graph, as they appear) into ``writer``.

    Options: ``exclude`` (regex), ``include_hidden``, ``qos_depth`` (1000),
    ``poll_period`` (0.25 s), ``on_subscribe(topic, type)``, ``log(text)``. The caller spins
    ``node`` and must call ``stop()`` before closing the writer. Returns the recorder
    (``.counts``, ``.subscribed``, ``.missing``).
    """
    return TopicRecorder(node, writer, topics, **options)


class _StopFlag:
    """SIGINT/SIGTERM set a flag instead of raising, so the bag is closed cleanly."""

    def __init__(self):
        self.set = False
        self.signal = None
        self._old = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, _frame):
        if self.set:  # second Ctrl-C: give up draining
            raise KeyboardInterrupt
        self.set = True
        self.signal = signum

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False


def _parse_metadata(items: list[str] | None) -> dict:
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise InputError(f"--metadata expects KEY=VALUE, got {item!r}")
        out[key.strip()] = value
    return out


@tool_handler
def cmd_record(args: argparse.Namespace) -> int:
    if not args.all and not args.topics:
        raise InputError("give topics to record or -a for all")
    out = Path(args.output)
    if out.exists():
        raise InputError("output bag already exists, not overwriting", source=str(out))
    metadata = _parse_metadata(args.metadata)
    with _StopFlag() as stop, RosSession("_retarget_bag_record", domain_id_of(args),
                                         fast_executor=not args.python_executor) as ros:
        with bagio.BagWriter(out, storage=args.storage, metadata=metadata) as writer:
            print(f"Recording to {out} ({args.storage}); Ctrl-C to stop", flush=True)

            def announce(topic, msgtype):
                print(f"Subscribed to {topic} [{msgtype}]", flush=True)

            def log(text):
                print(f"warning: {text}", file=sys.stderr, flush=True)

            recorder = record_topics(
                ros.node, writer, None if args.all else args.topics, exclude=args.exclude,
                include_hidden=args.include_hidden, qos_depth=args.qos_depth,
                keep_all=args.keep_all, on_subscribe=announce, log=log,
                use_message_info=not ros.events_executor)
            if recorder.missing:
                print(f"Waiting for: {', '.join(recorder.missing)}", flush=True)
            start = time.monotonic()
            try:
                while not stop.set:
                    if args.duration is not None and time.monotonic() - start >= args.duration:
                        break
                    ros.spin_once(0.05)
                # Drain what DDS already delivered, until 0.2 s without a new message (max 2 s).
                drain_end = time.monotonic() + 2.0
                recorder.last_message_time = time.monotonic()
                while (time.monotonic() < drain_end
                       and time.monotonic() - recorder.last_message_time < 0.2):
                    ros.spin_once(0.02)
            except KeyboardInterrupt:  # second Ctrl-C while draining
                pass
            recorder.stop()
            elapsed = time.monotonic() - start
        counts = writer.counts
    total = sum(counts.values())
    print(f"Recorded {total} messages in {elapsed:.2f} s to {out}", flush=True)
    for topic in sorted(counts):
        print(f"  {topic}: {counts[topic]}", flush=True)
    if recorder.missing:
        print(f"Never seen: {', '.join(recorder.missing)}", flush=True)
    return 0


# --------------------------------------------------------------------------------------------
# Info
# --------------------------------------------------------------------------------------------

def _fmt_time(ns: int) -> str:
    t = time.gmtime(ns // 1_000_000_000)
    sec, frac = divmod(int(ns), 1_000_000_000)
    return time.strftime("%Y-%m-%d %H:%M:%S", t) + f".{frac:09d} UTC ({sec}.{frac:09d})"


def _fmt_size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return str(n)


def format_summary(summary: dict) -> str:
    lines = [
        f"Files:             {', '.join(summary['files'])}",
        f"Bag size:          {_fmt_size(summary['size_bytes'])}",
        f"Storage id:        {summary['storage']}",
        f"Duration:          {summary['duration_s']:.3f}s",
        f"Start:             {_fmt_time(summary['start_ns'])}",
        f"End:               {_fmt_time(summary['end_ns'])}",
        f"Messages:          {summary['message_count']}",
        "Topic information:",
    ]
    for name, t in summary["topics"].items():
        freq = f"{t['frequency_hz']:.2f} Hz" if t.get("frequency_hz") else "-"
        qos = ", ".join(dict.fromkeys(f"{q['reliability'].lower()}/{q['durability'].lower()}"
                                      for q in t.get("qos", []))) or "-"
        lines.append(f"  Topic: {name} | Type: {t['type']} | Count: {t['count']} | "
                     f"Frequency: {freq} | QoS: {qos}")
    if summary.get("metadata"):
        lines.append("Metadata:")
        for key, value in sorted(summary["metadata"].items()):
            lines.append(f"  {key}: {value}")
    return "\n".join(lines)


@tool_handler
def cmd_info(args: argparse.Namespace) -> int:
    summary = bagio.bag_summary(args.bag, scan=not args.no_scan)
    if args.yaml:
        print(yaml.safe_dump(summary, sort_keys=False), end="")
    else:
        print(format_summary(summary))
    return 0


# --------------------------------------------------------------------------------------------
# Play
# --------------------------------------------------------------------------------------------

def _player_qos(topic_info: dict, depth: int):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    recorded = topic_info.get("qos") or []
    latched = bool(recorded) and all(q["durability"] == "TRANSIENT_LOCAL" for q in recorded)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


def play_bag(ros: RosSession, path, *, rate: float = 1.0, loop: bool = False,
             topics: list[str] | None = None, clock_hz: float | None = None,
             start_offset: float = 0.0, qos_depth: int = 1000, delay: float = 0.0,
             wait_for_subscribers: float | None = None,
             progress: Callable[[str], None] | None = None,
             stop: Callable[[], bool] | None = None) -> dict[str, int]:
    """Replay a bag on ``ros.node``; returns messages published per topic."""
    from rosgraph_msgs.msg import Clock

    if rate <= 0:
        raise InputError(f"--rate must be > 0 (got {rate})")
    topics = [normalize_topic(t) for t in topics] if topics else None
    summary = bagio.bag_summary(path, scan=False)
    info = bagio.bag_topics(path)
    selected = topics or list(info)
    bagio.read_bag(path, selected)  # validates topics and types before publishers exist
    publishers = {}
    for topic in selected:
        cls = import_message_class(info[topic]["type"])
        publishers[topic] = ros.node.create_publisher(cls, topic,
                                                      _player_qos(info[topic], qos_depth))
    clock_pub = None
    if clock_hz:
        from rclpy.qos import QoSProfile
        clock_pub = ros.node.create_publisher(Clock, "/clock", QoSProfile(depth=100))
    say = progress or (lambda _text: None)
    stop = stop or (lambda: False)

    if wait_for_subscribers:
        deadline = time.monotonic() + wait_for_subscribers
        while time.monotonic() < deadline and not stop():
            if all(p.get_subscription_count() > 0 for p in publishers.values()):
                break
            ros.spin_once(0.02)
        unmatched = [t for t, p in publishers.items() if p.get_subscription_count() == 0]
        if unmatched:
            say(f"no subscriber after {wait_for_subscribers:g} s on: {', '.join(unmatched)}")
    if delay > 0:
        ros.spin_for(delay)

    bag_start = summary["start_ns"]
    first_ns = bag_start + int(start_offset * 1e9)
    bag_end = summary["end_ns"]
    counts = {t: 0 for t in selected}
    total = sum(info[t]["count"] for t in selected)
    clock_period = 1.0 / clock_hz if clock_hz else None

    def publish_clock(bag_ns: int):
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(bag_ns), 1_000_000_000)
        clock_pub.publish(msg)

    while True:
        wall0 = time.monotonic()
        next_clock = wall0
        next_report = wall0 + 1.0
        done = 0

        def bag_time(wall: float, wall0: float = wall0) -> int:
            return first_ns + int((wall - wall0) * rate * 1e9)

        for topic, _typ, stamp, raw in bagio.read_bag(path, selected, start_ns=first_ns):
            target = wall0 + (stamp - first_ns) * 1e-9 / rate
            while True:
                if stop():
                    return counts
                now = time.monotonic()
                if clock_pub is not None and next_clock <= now and next_clock <= target:
                    publish_clock(bag_time(next_clock))
                    next_clock += clock_period
                    continue
                if now >= target:
                    break
                wake = min(target, next_clock) if clock_pub is not None else target
                time.sleep(max(0.0, min(wake - now, 0.05)))
            publishers[topic].publish(raw)
            counts[topic] += 1
            done += 1
            if time.monotonic() >= next_report:
                next_report += 1.0
                say(f"[play] bag time {(stamp - bag_start) * 1e-9:8.2f} / "
                    f"{(bag_end - bag_start) * 1e-9:.2f} s   {done}/{total} messages")
        if clock_pub is not None:
            publish_clock(bag_end)
        if not loop or stop():
            break
    return counts


def _wait_acked(publishers, timeout: float) -> bool:
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout
    ok = True
    for pub in publishers:
        left = max(0.0, deadline - time.monotonic())
        try:
            ok = pub.wait_for_all_acked(Duration(seconds=left)) and ok
        except Exception:
            ok = False
    return ok


@tool_handler
def cmd_play(args: argparse.Namespace) -> int:
    clock_hz = args.clock
    with RosSession("_retarget_bag_play", domain_id_of(args)) as ros:
        say = (lambda text: None) if args.quiet else (lambda text: print(text, flush=True))
        t0 = time.monotonic()
        interrupted = False
        try:
            counts = play_bag(ros, args.bag, rate=args.rate, loop=args.loop, topics=args.topics,
                              clock_hz=clock_hz, start_offset=args.start_offset,
                              qos_depth=args.qos_depth, delay=args.delay,
                              wait_for_subscribers=args.wait_for_subscribers, progress=say)
        except KeyboardInterrupt:
            interrupted = True
            counts = None
        if not interrupted:
            _wait_acked(ros.node.publishers, timeout=args.ack_timeout)
    if interrupted:
        print("interrupted", flush=True)
        return 130
    total = sum(counts.values())
    print(f"Played {total} messages in {time.monotonic() - t0:.2f} s", flush=True)
    for topic in sorted(counts):
        print(f"  {topic}: {counts[topic]}", flush=True)
    return 0


# --------------------------------------------------------------------------------------------
# argparse
# --------------------------------------------------------------------------------------------

def build(parser: argparse.ArgumentParser) -> None:
    """Add the info/play/record subcommands to ``parser``."""
    sub = parser.add_subparsers(dest="bag_command", metavar="{info,play,record}")
    parser.set_defaults(func=lambda _args: (parser.print_help(), 2)[1])

    p = sub.add_parser("info", help="summary of a bag")
    p.add_argument("bag", help="bag directory, .mcap or .db3 file")
    p.add_argument("--yaml", action="store_true", help="machine-readable YAML output")
    p.add_argument("--no-scan", action="store_true",
                   help="use the index only (fast; no per-topic frequency)")
    add_common_options(p)
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("play", help="publish a bag's messages, paced by their timestamps")
    p.add_argument("bag")
    p.add_argument("-r", "--rate", type=float, default=1.0, help="speed factor (default 1)")
    p.add_argument("-l", "--loop", action="store_true", help="repeat forever")
    p.add_argument("--topics", nargs="+", default=None, help="only these topics")
    p.add_argument("--clock", nargs="?", type=float, const=100.0, default=None, metavar="HZ",
                   help="publish /clock from bag time (default 100 Hz)")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                   help="start S seconds into the bag")
    p.add_argument("--qos-depth", type=int, default=1000, help="publisher depth (default 1000)")
    p.add_argument("--delay", type=float, default=0.0, metavar="S",
                   help="sleep S seconds after creating the publishers")
    p.add_argument("--wait-for-subscribers", nargs="?", type=float, const=10.0, default=None,
                   metavar="S", help="wait up to S s (default 10) until every publisher is "
                   "matched before playing")
    p.add_argument("--ack-timeout", type=float, default=5.0,
                   help="at the end, wait up to S s for reliable subscribers to acknowledge")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    add_common_options(p)
    p.set_defaults(func=cmd_play)

    p = sub.add_parser("record", help="record topics into a bag")
    p.add_argument("topics", nargs="*", help="topics to record")
    p.add_argument("-o", "--output", required=True, help="output bag directory (must not exist)")
    p.add_argument("-a", "--all", action="store_true", help="record every topic that appears")
    p.add_argument("-s", "--storage", choices=bagio.STORAGES, default="mcap")
    p.add_argument("-d", "--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds")
    p.add_argument("-x", "--exclude", default=None, metavar="REGEX",
                   help="with -a: skip topics matching REGEX")
    p.add_argument("--include-hidden", action="store_true", help="with -a: hidden topics too")
    p.add_argument("--qos-depth", type=int, default=1000,
                   help="subscription depth (default 1000)")
    p.add_argument("--keep-all", action="store_true",
                   help="KEEP_ALL subscriptions: with KEEP_ALL publishers nothing is lost, but a "
                   "slow recorder then slows the publishers down")
    p.add_argument("--python-executor", action="store_true",
                   help="use rclpy's Python SingleThreadedExecutor instead of the C++ "
                   "EventsExecutor")
    p.add_argument("--metadata", action="append", metavar="KEY=VALUE",
                   help="bag-level metadata (repeatable), e.g. source_file=walk.c3d")
    add_common_options(p)
    p.set_defaults(func=cmd_record)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``bag`` command group to an argparse subparsers object."""
    return add_group(subparsers, "bag", "record, inspect and play bags", build)


def main(argv: list[str] | None = None) -> int:
    return run_group("retarget-ros bag", build, argv)


if __name__ == "__main__":
    sys.exit(main())
