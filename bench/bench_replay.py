"""Replay throughput: the mocap player (its own process, started by the orchestrator) replays a
bundled bag at 1x and at 10x to a subscriber in this process (another process); prints frames
sent, received, lost and the receive rate per replay rate, side by side.

    .venv/bin/python bench/bench_replay.py [--bag cmu_60_01_salsa] [--rates 1 10] [--quick]

The end of a run is the player's clip-END event on /mocap/clip (latched), then a bounded drain
for frames still in flight (until the count reaches the clip's frame count or stops changing).
Sent = the frames the player published (its "ended (N frames)" log line; the clip's frame count
if that line is missing). The subscriber uses the graph's STREAM QoS (reliable, depth 1000) and
deserialises every frame (a real consumer's cost), recording only arrival time and frame index.
"""

from __future__ import annotations

import argparse
import itertools
import re
import threading
import time

from _bench import (
    Participant,
    bag_path,
    check_domain,
    domain_arg,
    graph_log_tail,
    report,
    wait_stable,
)

from retarget_ros.graph_spec import graph_nodes
from retarget_ros.orchestrator import Graph


def run_rate(bag, rate: float, domain_id: int) -> dict:
    from retarget_msgs.msg import ClipInfo, MocapFrame

    from retarget_ros.ros.qos import LATCHED, STREAM

    part = Participant(domain_id, name="bench_replay_sub")
    arrivals: list[float] = []
    indices: list[int] = []
    stamps: list[float] = []
    state = {"clip": None, "start": None}
    ended = threading.Event()

    def on_frame(msg):
        arrivals.append(time.monotonic())
        indices.append(msg.frame_index)
        stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)

    def on_clip(info):
        if info.event == ClipInfo.EVENT_START:
            state["clip"], state["start"] = info.clip_id, info
        elif info.event == ClipInfo.EVENT_END and info.clip_id == state["clip"]:
            state["at_end"] = len(arrivals)  # frames already handled when END is handled (same executor)
            ended.set()

    sub = part.node.create_subscription(MocapFrame, "/mocap/frames", on_frame, STREAM)
    part.node.create_subscription(ClipInfo, "/mocap/clip", on_clip, LATCHED)
    specs = graph_nodes(["mocap_player"], source=str(bag),
                        overrides={"mocap_player": {"rate": float(rate), "autostart": False, "loop": False}})
    graph = Graph(specs, domain_id=domain_id, echo_logs=False)
    try:
        graph.start()
        graph.wait_ready(timeout=60.0, probe=part)
        # The frames are volatile: the player must have matched this subscriber before it starts.
        part.wait_until(lambda: sub.get_publisher_count() >= 1, 30.0, "player's /mocap/frames publisher")
        t_start = time.monotonic()
        part.call_trigger("/mocap_player/start")
        part.wait_until(lambda: state["start"] is not None, 30.0, "clip START event")
        info = state["start"]
        timeout_s = 30.0 + 1.5 * info.frame_count / (info.frame_rate_hz * rate)
        if not ended.wait(timeout_s):
            graph.raise_if_failed()
            raise TimeoutError(f"no clip END within {timeout_s:.0f} s at {rate:g}x")
        t_end = time.monotonic()
        expected = int(info.frame_count)
        drain_s = wait_stable(lambda: len(arrivals), expected, timeout_s=10.0, quiet_s=1.0)
        graph.raise_if_failed()
        sent = expected
        # The player's own count, from its log line "clip 'X' ended (N frames)" (logged just after END).
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            m = next((re.search(r"ended \((\d+) frames\)", ln) for ln in graph.logs["mocap_player"]
                      if "ended (" in ln), None)
            if m:
                sent = int(m.group(1))
                break
            time.sleep(0.02)
    except Exception:
        print(f"player log tail:\n{graph_log_tail(graph)}")
        raise
    finally:
        graph.stop()
        part.close()
    n = len(arrivals)
    got = set(indices)
    missing = [i for i in range(expected) if i not in got]
    span = arrivals[-1] - arrivals[0] if n > 1 else float("nan")
    return {
        "rate": rate, "clip": info.clip_id, "clip_hz": info.frame_rate_hz, "sent": sent, "received": n,
        "lost": sent - n, "duplicates": n - len(got), "first_missing": missing[:5], "n_missing": len(missing),
        "recv_rate_hz": (n - 1) / span if n > 1 else float("nan"),
        "nominal_hz": info.frame_rate_hz * rate, "play_s": t_end - t_start, "drain_s": drain_s,
        "out_of_order": sum(1 for a, b in itertools.pairwise(indices) if b < a),
        "after_end": n - state.get("at_end", n),
        "arrivals": arrivals, "stamps": stamps, "indices": indices,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bag", default="cmu_60_01_salsa", help="bundled bag name or path")
    ap.add_argument("--rates", type=float, nargs="+", default=[1.0, 10.0])
    ap.add_argument("--quick", action="store_true", help="short clip (functional_walk, 438 frames)")
    domain_arg(ap, 70)
    args = ap.parse_args()
    check_domain(args.domain_id)
    bag = bag_path("functional_walk" if args.quick and args.bag == "cmu_60_01_salsa" else args.bag)
    results = []
    for i, rate in enumerate(args.rates):
        # A fresh domain id per run: no discovery leftovers of the previous player.
        dom = 70 + (args.domain_id - 70 + i) % 10
        print(f"replaying {bag.name} at {rate:g}x (domain {dom}) ...", flush=True)
        r = run_rate(bag, rate, dom)
        results.append(r)
        print(f"  done: {r['received']}/{r['sent']} in {r['play_s']:.2f} s (+{r['drain_s']:.2f} s drain)", flush=True)

    rows = [("rate", lambda r: f"{r['rate']:g}x"), ("clip", lambda r: r["clip"][:22]),
            ("frames sent", lambda r: r["sent"]), ("frames received", lambda r: r["received"]),
            ("frames lost", lambda r: r["lost"]), ("missing indices", lambda r: r["n_missing"]),
            ("duplicates", lambda r: r["duplicates"]), ("out of order", lambda r: r["out_of_order"]),
            ("nominal rate [Hz]", lambda r: f"{r['nominal_hz']:.0f}"),
            ("receive rate [Hz]", lambda r: f"{r['recv_rate_hz']:.1f}"),
            ("arrived after END", lambda r: r["after_end"]),
            ("START..END [s]", lambda r: f"{r['play_s']:.2f}"), ("drain after END [s]", lambda r: f"{r['drain_s']:.2f}")]
    print()
    print(f"{'':22s}" + "".join(f"{rows[0][1](r):>24s}" for r in results))
    for label, fn in rows[1:]:
        print(f"{label:22s}" + "".join(f"{fn(r)!s:>24s}" for r in results))
    for r in results:
        if r["n_missing"]:
            print(f"  {r['rate']:g}x: first missing frame indices {r['first_missing']}")
    for r in results:
        tag = f"replay_{r['rate']:g}x"
        note = f"{r['clip']} {r['sent']} frames @ {r['clip_hz']:g} Hz x{r['rate']:g}, STREAM QoS, player process -> bench process"
        report(f"{tag}_sent", r["sent"], "frames", note)
        report(f"{tag}_received", r["received"], "frames", note)
        report(f"{tag}_lost", r["lost"], "frames", note)
        report(f"{tag}_recv_rate", r["recv_rate_hz"], "Hz", f"nominal {r['nominal_hz']:.0f} Hz")
        report(f"{tag}_after_end", r["after_end"], "frames",
               "frames handled after the clip END event (END overtakes frames still queued)")
    return 0 if all(r["lost"] == 0 for r in results if r["rate"] <= 1.0) else 1


if __name__ == "__main__":
    raise SystemExit(main())
