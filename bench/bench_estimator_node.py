"""Per-frame latency of the human-ZMP estimator NODE: player process -> estimator process -> this
process. For each /human/zmp output, the time from when this process received the frame it
belongs to (same stamp) to when it received the ZMP. That includes the differentiation window
(the output is for the frame ~10 frames back at 120 Hz), the node's batching and two hops.

    .venv/bin/python bench/bench_estimator_node.py [--bag cmu_05_02_modern_dance] [--quick]
"""

from __future__ import annotations

import argparse
import threading
import time

import numpy as np
from _bench import Participant, bag_path, check_domain, domain_arg, report

from retarget_ros.graph_spec import graph_nodes
from retarget_ros.orchestrator import Graph


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--bag", default="cmu_05_02_modern_dance")
    ap.add_argument("--quick", action="store_true", help="replay at 4x")
    domain_arg(ap, 78)
    args = ap.parse_args()
    check_domain(args.domain_id)
    from geometry_msgs.msg import PointStamped
    from retarget_msgs.msg import ClipInfo, MocapFrame

    from retarget_ros.ros.qos import LATCHED, STREAM

    part = Participant(args.domain_id, name="bench_estimator")
    frame_seen: dict[int, float] = {}
    zmp_seen: dict[int, float] = {}
    ended = threading.Event()
    key = lambda s: s.sec * 1_000_000_000 + s.nanosec  # noqa: E731
    part.node.create_subscription(MocapFrame, "/mocap/frames", lambda m: frame_seen.setdefault(key(m.header.stamp), time.monotonic()), STREAM)
    part.node.create_subscription(PointStamped, "/human/zmp", lambda m: zmp_seen.setdefault(key(m.header.stamp), time.monotonic()), STREAM)
    part.node.create_subscription(ClipInfo, "/mocap/clip", lambda m: ended.set() if m.event == ClipInfo.EVENT_END else None, LATCHED)
    rate = 4.0 if args.quick else 1.0
    specs = graph_nodes(["mocap_player", "human_zmp_estimator"], source=str(bag_path(args.bag)),
                        overrides={"mocap_player": {"rate": rate, "autostart": False}})
    graph = Graph(specs, domain_id=args.domain_id, echo_logs=False)
    try:
        graph.start()
        graph.wait_ready(timeout=60.0, probe=part)
        part.call_trigger("/mocap_player/start")
        if not ended.wait(300):
            raise TimeoutError("no clip END")
        part.wait_until(lambda: len(zmp_seen) >= 0.95 * len(frame_seen), 10.0, "ZMP outputs")
    finally:
        graph.stop()
        part.close()
    lat = np.array([zmp_seen[k] - frame_seen[k] for k in zmp_seen if k in frame_seen]) * 1e3
    frames, outputs = len(frame_seen), len(zmp_seen)
    print(f"{args.bag} at {rate:g}x: {frames} frames in, {outputs} ZMP out; node latency "
          f"p50 {np.percentile(lat, 50):.1f} ms, p99 {np.percentile(lat, 99):.1f} ms (includes the window delay)")
    report("estimator_node_latency_p50", np.percentile(lat, 50), "ms", f"{args.bag} at {rate:g}x")
    report("estimator_node_latency_p99", np.percentile(lat, 99), "ms", f"{args.bag} at {rate:g}x")
    report("estimator_node_outputs", outputs, "frames", f"of {frames} frames in")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
