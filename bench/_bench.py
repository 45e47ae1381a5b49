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


def use_package_from(checkout: str | None) -> None:
    """Import retarget_ros from another checkout of the project (ahead of this one's, which this
    module put first): a bench run in a subprocess for an A/B comparison of two checkouts."""
    if not checkout:
        return
    sys.path.insert(0, str(Path(checkout).resolve()))
    import retarget_ros

    if not Path(retarget_ros.__file__).resolve().is_relative_to(Path(checkout).resolve()):
        raise SystemExit(f"retarget_ros imported from {retarget_ros.__file__}, not from {checkout}")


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
    """This bench process's own ROS participant: the project's GraphProbe (own context, localhost
    discovery, explicit domain id), spun in a background thread unless ``spin_thread=False``."""

    def __new__(cls, domain_id: int, name: str = "bench_participant", spin_thread: bool = True):
        from retarget_ros.tools.graph_probe import GraphProbe

        probe = GraphProbe(domain_id, name=name, threads=1, spin_thread=spin_thread)
        probe.domain_id = domain_id
        return probe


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
