"""Soak: the player with loop=true on a bundled bag at 1x for --minutes, with the human-ZMP
estimator consuming. Prints frames sent vs received (this process's subscriber, and the
estimator's own frames_in from /pipeline/metrics), every node process's RSS at the start, after
the first lap and at the end (psutil), and whether memory is flat (end/start ratio).

    .venv/bin/python bench/soak.py [--minutes 10] [--bag functional_walk] [--tolerance 0.10]
    .venv/bin/python bench/soak.py --minutes 0.5          # quick

Runs until the first lap END after --minutes (so every counted lap is complete), then a bounded
drain. Loss must be 0 (exit status 1 otherwise, or when memory grows beyond the tolerance).
"""

from __future__ import annotations

import argparse
import json
import os
import threading
import time
from collections import defaultdict

from _bench import (
    Participant,
    bag_path,
    check_domain,
    domain_arg,
    graph_log_tail,
    report,
    rss_bytes,
    wait_stable,
)

from retarget_ros.graph_spec import graph_nodes
from retarget_ros.orchestrator import Graph

MB = 1024 * 1024


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--quick", action="store_true", help="same as --minutes 0.5")
    ap.add_argument("--bag", default="functional_walk", help="bundled bag name or path (438 frames: a lap every 3.65 s)")
    ap.add_argument("--tolerance", type=float, default=0.10, help="flat memory: end/start RSS ratio <= 1 + tolerance")
    ap.add_argument("--sample-s", type=float, default=5.0, help="RSS sampling period")
    domain_arg(ap, 76)
    args = ap.parse_args()
    check_domain(args.domain_id)
    minutes = 0.5 if args.quick else args.minutes
    bag = bag_path(args.bag)

    from retarget_msgs.msg import ClipInfo, MocapFrame
    from std_msgs.msg import String

    from retarget_ros.ros.qos import LATCHED, STREAM

    part = Participant(args.domain_id, name="bench_soak_sub")
    lock = threading.Lock()
    recv = defaultdict(int)          # clip_id (per lap) -> frames this process received
    starts: dict[str, ClipInfo] = {}  # clip_id -> START info
    ends: list[str] = []              # clip ids of completed laps, in order
    est = {}                          # clip_id -> estimator metrics
    lap_end = threading.Condition(lock)

    def on_frame(msg):
        with lock:
            recv[msg.clip_id] += 1

    def on_clip(info):
        with lock:
            if info.event == ClipInfo.EVENT_START:
                starts[info.clip_id] = info
            elif info.event == ClipInfo.EVENT_END:
                ends.append(info.clip_id)
                lap_end.notify_all()

    def on_metrics(msg):
        try:
            m = json.loads(msg.data)
        except json.JSONDecodeError:
            return
        if m.get("stage") == "human_zmp":
            with lock:
                est[m.get("clip")] = m.get("metrics", {})

    sub = part.node.create_subscription(MocapFrame, "/mocap/frames", on_frame, STREAM)
    part.node.create_subscription(ClipInfo, "/mocap/clip", on_clip, LATCHED)
    part.node.create_subscription(String, "/pipeline/metrics", on_metrics, LATCHED)

    specs = graph_nodes(["mocap_player", "human_zmp_estimator"], source=str(bag),
                        overrides={"mocap_player": {"rate": 1.0, "loop": True, "autostart": False}})
    graph = Graph(specs, domain_id=args.domain_id, echo_logs=False)
    samples: list[tuple[float, dict]] = []

    def sample(t0):
        pids = graph.pids()
        pids["bench (subscriber)"] = os.getpid()
        samples.append((time.monotonic() - t0, {n: rss_bytes(p) for n, p in pids.items()}))

    try:
        graph.start()
        graph.wait_ready(timeout=60.0, probe=part)
        # The player must see both subscribers (this one and the estimator's) before frames start.
        part.wait_until(lambda: sub.get_publisher_count() >= 1 and part.node.count_subscribers("/mocap/frames") >= 2,
                        30.0, "player and estimator on /mocap/frames")
        print(f"soak: {bag.name} looped at 1x for {minutes:g} min, estimator consuming (domain {args.domain_id}); "
              f"pids {graph.pids()}", flush=True)
        t0 = time.monotonic()
        part.call_trigger("/mocap_player/start")
        sample(t0)
        deadline = t0 + minutes * 60.0
        next_sample = t0 + args.sample_s
        first_lap_sample = None
        last_print = t0
        with lock:
            while True:
                lap_end.wait(timeout=0.5)
                if graph.failure is not None:
                    raise graph.failure
                now = time.monotonic()
                if ends and first_lap_sample is None:
                    lock.release()
                    try:
                        sample(t0)
                    finally:
                        lock.acquire()
                    first_lap_sample = len(samples) - 1
                if now >= next_sample:
                    lock.release()
                    try:
                        sample(t0)
                    finally:
                        lock.acquire()
                    next_sample += args.sample_s
                if now - last_print >= 30.0:
                    last_print = now
                    print(f"  {now - t0:6.0f} s: {len(ends)} laps, received {sum(recv.values())} frames", flush=True)
                if now >= deadline and ends:
                    break
                if now > deadline + 120.0:
                    raise TimeoutError("no lap END within 120 s after the deadline")
        t_stop = time.monotonic()
        laps = list(ends)
        info = starts.get(laps[0]) or next(iter(starts.values()))
        per_lap = int(info.frame_count)
        last = laps[-1]
        wait_stable(lambda: recv[last], per_lap, timeout_s=5.0, quiet_s=1.0)
        # The estimator publishes its metrics when it has handled END of its current lap.
        wait_stable(lambda: sum(1 for c in laps if c in est), len(laps), timeout_s=5.0, quiet_s=1.0)
        sample(t0)
    except BaseException:
        print(f"node log tail:\n{graph_log_tail(graph)}")
        graph.stop()
        part.close()
        raise
    codes = graph.stop()
    with lock:
        sent = per_lap * len(laps)
        received = sum(recv[c] for c in laps)
        est_in = sum(int(est[c].get("frames_in", 0)) for c in laps if c in est)
        est_laps = sum(1 for c in laps if c in est)
        bad_laps = [(c, recv[c]) for c in laps if recv[c] != per_lap]
        est_short = [(c, est[c].get("frames_in")) for c in laps if c in est and est[c].get("frames_in") != per_lap]
    part.close()

    start_rss, end_rss = samples[0][1], samples[-1][1]
    lap1_rss = samples[first_lap_sample][1] if first_lap_sample is not None else start_rss
    print()
    print(f"ran {t_stop - t0:.1f} s: {len(laps)} laps of {per_lap} frames ({info.clip_id.split('#')[0]})")
    print(f"  frames sent {sent}, received by this process {received}, lost {sent - received}")
    print(f"  estimator frames_in {est_in} over {est_laps}/{len(laps)} laps with metrics, lost {per_lap * est_laps - est_in}")
    if bad_laps:
        print(f"  laps short at this process: {bad_laps[:5]}")
    if est_short:
        print(f"  laps short at the estimator (clip, frames_in): {est_short[:5]}")
    print(f"  {'process':28s} {'RSS start':>10s} {'after lap 1':>12s} {'RSS end':>10s} {'end/start':>10s} {'end/lap1':>9s}")
    flat = True
    for name in start_rss:
        a, b, c = start_rss[name], lap1_rss.get(name), end_rss.get(name)
        if a is None or c is None:
            print(f"  {name:28s} (gone)")
            flat = False
            continue
        ratio = c / a
        ratio1 = c / b if b else float("nan")
        flat &= ratio <= 1.0 + args.tolerance
        print(f"  {name:28s} {a / MB:8.1f}MB {b / MB if b else float('nan'):10.1f}MB {c / MB:8.1f}MB {ratio:10.3f} {ratio1:9.3f}")
        key = name.split(" ")[0]
        report(f"soak_rss_start_{key}", a / MB, "MB", "at data start")
        report(f"soak_rss_end_{key}", c / MB, "MB", f"after {t_stop - t0:.0f} s")
        report(f"soak_rss_ratio_{key}", ratio, "x", "end/start")
        report(f"soak_rss_ratio_after_lap1_{key}", ratio1, "x", "end/after the first lap (warm-up excluded)")
    trend = [(t, sum(v for v in s.values() if v) / MB) for t, s in samples]
    print("  total RSS over time [s: MB]: " + ", ".join(f"{t:.0f}: {m:.1f}" for t, m in trend[:: max(1, len(trend) // 12)]))
    print(f"memory flat (end/start <= {1 + args.tolerance:.2f} for every process): {'yes' if flat else 'NO'}")
    lost = sent - received
    est_lost = per_lap * est_laps - est_in
    print(f"loss at 1x: {'0 (ok)' if lost == 0 else f'{lost} (FAIL)'}; estimator: "
          f"{'0 (ok)' if est_lost == 0 and est_laps == len(laps) else f'{est_lost} lost, {len(laps) - est_laps} laps without metrics (FAIL)'}")
    print(f"exit codes: {codes}")
    note = f"{bag.name} looped at 1x, {len(laps)} laps, {t_stop - t0:.0f} s"
    report("soak_frames_sent", sent, "frames", note)
    report("soak_frames_received", received, "frames", note + ", bench subscriber")
    report("soak_frames_lost", lost, "frames", note + ", bench subscriber")
    report("soak_estimator_frames_lost", est_lost, "frames", f"{note}, estimator frames_in from /pipeline/metrics ({est_laps} laps)")
    report("soak_memory_flat", 1.0 if flat else 0.0, "bool", f"every node end/start RSS <= {1 + args.tolerance:.2f}")
    return 0 if lost == 0 and est_lost == 0 and est_laps == len(laps) and flat else 1


if __name__ == "__main__":
    raise SystemExit(main())
