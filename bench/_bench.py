"""Shared helpers of the transport benches (bench_replay, bench_latency, soak) and run_all.

Protocol: a bench prints whatever it likes for people, plus one line per machine-readable result:

    BENCH_RESULT {"metric": "replay_1x_lost", "value": 0.0, "unit": "frames", "note": "..."}

``report()`` prints that line; ``bench/run_all.py`` collects every such line of every bench.
"""

from __future__ import annotations

import json
import math
import os
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

PREFIX = "BENCH_RESULT "
BAGS = ROOT / "bags"


def report(metric: str, value, unit: str, note: str = "") -> dict:
    """Print one BENCH_RESULT line (value: a number, or None when it could not be measured)."""
    if value is not None:
        value = float(value)
        if not math.isfinite(value):
            value = None
    rec = {"metric": str(metric), "value": value, "unit": str(unit), "note": str(note)}
    print(PREFIX + json.dumps(rec), flush=True)
    return rec


def parse_result_line(line: str) -> dict | None:
    """The record of a BENCH_RESULT line, or None for any other line (or a malformed one)."""
    line = line.strip()
    if not line.startswith(PREFIX):
        return None
    try:
        rec = json.loads(line[len(PREFIX):])
    except json.JSONDecodeError:
        return None
    if not isinstance(rec, dict) or "metric" not in rec or "value" not in rec:
        return None
    rec.setdefault("unit", "")
    rec.setdefault("note", "")
    return rec


def percentile(values, q: float) -> float:
    """q-th percentile (0..100), linear interpolation; NaN for no values."""
    xs = sorted(values)
    if not xs:
        return float("nan")
    pos = (len(xs) - 1) * q / 100.0
    lo = math.floor(pos)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def bag_path(name: str) -> Path:
    p = Path(name)
    if p.exists():
        return p.resolve()
    p = BAGS / name
    if not p.exists():
        raise SystemExit(f"no bag '{name}' (bundled: {', '.join(sorted(d.name for d in BAGS.iterdir() if d.is_dir()))})")
    return p


def rss_bytes(pid: int) -> int | None:
    import psutil

    try:
        return psutil.Process(pid).memory_info().rss
    except (psutil.NoSuchProcess, psutil.AccessDenied):
        return None


class Participant:
    """This bench process's own ROS participant (own context), spun in a background thread or not.

    Also usable as the ``probe`` of ``Graph.wait_ready`` (node_names / wait_for_graph_change)."""

    def __init__(self, domain_id: int, name: str = "bench_participant", spin_thread: bool = True):
        from retarget_ros.ros_env import apply_ros_environment

        apply_ros_environment(domain_id)  # LOCALHOST discovery + explicit domain id, before rclpy starts
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.domain_id = domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = None
        if spin_thread:
            self._thread = threading.Thread(target=self._spin, daemon=True, name=f"spin-{name}")
            self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001, S110 - the executor was shut down by close()
            pass

    # --- Graph.wait_ready probe interface ------------------------------------------------------
    def node_names(self) -> set[str]:
        return {n for n, _ns in self.node.get_node_names_and_namespaces()}

    def wait_for_graph_change(self, timeout_s: float) -> None:
        if self._thread is None:
            self.executor.spin_once(timeout_sec=timeout_s)
        else:
            # rclpy has no wait on graph events: discovery is processed by the spin thread.
            time.sleep(timeout_s)

    # --- helpers --------------------------------------------------------------------------------
    def wait_until(self, cond, timeout_s: float, what: str, poll_s: float = 0.02) -> None:
        """Discovery has no event in rclpy: poll cond() until true or raise TimeoutError."""
        deadline = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{what} not within {timeout_s:.0f} s")
            if self._thread is None:
                self.executor.spin_once(timeout_sec=poll_s)
            else:
                time.sleep(poll_s)

    def call_trigger(self, service: str, timeout_s: float = 15.0) -> str:
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, service)
        try:
            if not client.wait_for_service(timeout_sec=timeout_s):
                raise RuntimeError(f"service {service} not available after {timeout_s:.0f} s")
            future = client.call_async(Trigger.Request())
            done = threading.Event()
            future.add_done_callback(lambda _f: done.set())
            if self._thread is None:
                self.executor.spin_until_future_complete(future, timeout_sec=timeout_s)
            elif not done.wait(timeout_s):
                raise RuntimeError(f"service {service} did not answer within {timeout_s:.0f} s")
            res = future.result()
            if res is None or not res.success:
                raise RuntimeError(f"service {service} refused: {getattr(res, 'message', 'no answer')}")
            return res.message
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)
        if self._thread is not None:
            self._thread.join(timeout=2.0)


def wait_stable(count_fn, expected: int, timeout_s: float = 5.0, quiet_s: float = 0.5) -> float:
    """Bounded drain after a clip end: until count_fn() reaches expected, or stops changing for
    quiet_s, or timeout_s. Returns the time waited (s)."""
    t0 = time.monotonic()
    last, last_change = count_fn(), t0
    while True:
        now = time.monotonic()
        n = count_fn()
        if n >= expected or now - t0 > timeout_s:
            return now - t0
        if n != last:
            last, last_change = n, now
        elif now - last_change > quiet_s:
            return now - t0
        time.sleep(0.01)


def graph_log_tail(graph, lines: int = 15) -> str:
    out = []
    for name, log in graph.logs.items():
        for line in log[-lines:]:
            out.append(f"  [{name}] {line}")
    return "\n".join(out)


def domain_arg(ap, default: int) -> None:
    ap.add_argument("--domain-id", type=int, default=int(os.environ.get("BENCH_DOMAIN_ID", default)),
                    help=f"ROS domain id (70-79 reserved for the benches; default {default})")


def check_domain(domain_id: int) -> None:
    if not 70 <= domain_id <= 79:
        raise SystemExit(f"--domain-id {domain_id}: the benches use domain ids 70-79 only")
