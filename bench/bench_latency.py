"""Node-to-node latency across processes, three ways:

1. ping-pong: this process publishes std_msgs/Float64MultiArray (60 float64) on /bench/ping at
   100 Hz, an echo process (this file with --echo) republishes each on /bench/pong; the round trip
   is measured on one clock (this process's), one-way = RTT / 2. Reliable QoS, depth 10.
2. /mocap/frames from the player process at 1x: the frames carry replay (sim) stamps
   stamp_k = t0 + k / rate and the player paces them on the shared monotonic clock, so
   receive_k - stamp_k = offset + delay_k; the offset is estimated as the minimum over the clip and
   the figure is the delay ABOVE THE FASTEST FRAME (it includes the player's pacing jitter).
3. /map_dynamic service round trip (retarget_msgs/srv/MapDynamic) with a small invalid request
   (zmp_method='bench_invalid', empty motion: answered at once with STATUS_INVALID_REQUEST), from a
   persistent client whose executor is spun in this thread (spin_once loop); then the whole call
   for a 10 s clip at 100 Hz (synthetic sway, G1: serialisation, transfer both ways, validation,
   the dynamic mapping) beside the same mapping called as a library function in this process.

    .venv/bin/python bench/bench_latency.py [--quick] [--pings 2000] [--calls 500]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from _bench import (
    Participant,
    bag_path,
    check_domain,
    domain_arg,
    graph_log_tail,
    percentile,
    report,
)

from retarget_ros.graph_spec import graph_nodes
from retarget_ros.orchestrator import Graph, _die_with_parent
from retarget_ros.ros_env import apply_ros_environment, ros_environment

PING, PONG = "/bench/ping", "/bench/pong"
PAYLOAD = 60  # float64 per message


def _qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


def echo_main(domain_id: int) -> int:
    """The echo process: every /bench/ping message back on /bench/pong."""
    apply_ros_environment(domain_id)
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray

    rclpy.init(domain_id=domain_id)
    node = rclpy.create_node("bench_echo", start_parameter_services=False)
    pub = node.create_publisher(Float64MultiArray, PONG, _qos())
    node.create_subscription(Float64MultiArray, PING, pub.publish, _qos())
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    try:
        ex.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def stats_ms(xs: list[float]) -> dict:
    ms = [x * 1e3 for x in xs]
    return {"n": len(ms), "min": min(ms) if ms else float("nan"), "p50": percentile(ms, 50),
            "p90": percentile(ms, 90), "p99": percentile(ms, 99), "max": max(ms) if ms else float("nan")}


def fmt(s: dict) -> str:
    return (f"n={s['n']}  min {s['min']:.3f}  p50 {s['p50']:.3f}  p90 {s['p90']:.3f}  "
            f"p99 {s['p99']:.3f}  max {s['max']:.3f} ms")


def ping_pong(domain_id: int, n: int, rate_hz: float = 100.0, warmup: int = 20) -> dict:
    from std_msgs.msg import Float64MultiArray

    echo = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--echo", "--domain-id", str(domain_id)],
                            env=ros_environment(domain_id), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            preexec_fn=_die_with_parent)  # noqa: PLW1509 - as the orchestrator does
    part = Participant(domain_id, name="bench_pinger", spin_thread=False)
    got: dict[int, float] = {}

    def on_pong(msg):
        got[int(msg.data[0])] = time.perf_counter()

    try:
        pub = part.node.create_publisher(Float64MultiArray, PING, _qos())
        sub = part.node.create_subscription(Float64MultiArray, PONG, on_pong, _qos())
        part.wait_until(lambda: echo.poll() is not None or (pub.get_subscription_count() >= 1 and sub.get_publisher_count() >= 1),
                        30.0, "echo process discovery")
        if echo.poll() is not None:
            raise RuntimeError(f"echo process exited ({echo.returncode}): {echo.stdout.read()[-2000:]}")
        msg = Float64MultiArray(data=[0.0] * PAYLOAD)
        rtts: list[float] = []
        lost = 0
        period = 1.0 / rate_hz
        # First make sure both directions are matched: ping until one comes back.
        seq = -1
        deadline = time.monotonic() + 15.0
        while not got:
            if time.monotonic() > deadline:
                raise TimeoutError("no pong within 15 s")
            msg.data[0] = float(seq)
            pub.publish(msg)
            part.executor.spin_once(timeout_sec=0.05)
            seq -= 1
        got.clear()
        t0 = time.perf_counter()
        for k in range(warmup + n):
            delay = t0 + k * period - time.perf_counter()
            if delay > 0:
                time.sleep(delay)  # pacing the pings, not synchronisation
            msg.data[0] = float(k)
            t_send = time.perf_counter()
            pub.publish(msg)
            wait_until = t_send + 1.0
            while k not in got:
                left = wait_until - time.perf_counter()
                if left <= 0:
                    break
                part.executor.spin_once(timeout_sec=left)
            if k < warmup:
                continue
            if k in got:
                rtts.append(got[k] - t_send)
            else:
                lost += 1
        return {"rtt": stats_ms(rtts), "one_way": stats_ms([r / 2 for r in rtts]), "lost": lost, "sent": n}
    finally:
        part.close()
        if echo.poll() is None:
            echo.terminate()
            try:
                echo.wait(timeout=5)
            except subprocess.TimeoutExpired:
                echo.kill()
                echo.wait()


def frame_delay(domain_id: int, bag) -> dict:
    from bench_replay import run_rate

    r = run_rate(bag, 1.0, domain_id)
    diffs = [a - s for a, s in zip(r["arrivals"], r["stamps"])]
    base = min(diffs)
    return {"excess": stats_ms([d - base for d in diffs]), "received": r["received"], "sent": r["sent"], "clip": r["clip"]}


def service_rtt(domain_id: int, calls: int, warmup: int = 20) -> dict:
    from retarget_msgs.srv import MapDynamic

    part = Participant(domain_id, name="bench_service_client", spin_thread=False)
    graph = Graph(graph_nodes(["dynamic_mapping_service"]), domain_id=domain_id, echo_logs=False)
    try:
        graph.start()
        client = part.node.create_client(MapDynamic, "/map_dynamic")
        deadline = time.monotonic() + 90.0
        while not client.wait_for_service(timeout_sec=0.5):
            graph.raise_if_failed()
            if time.monotonic() > deadline:
                raise TimeoutError("/map_dynamic not available within 90 s")
        req = MapDynamic.Request()
        req.zmp_method = "bench_invalid"
        rtts: list[float] = []
        statuses: dict[int, int] = {}
        timeouts = 0
        for k in range(warmup + calls):
            t0 = time.perf_counter()
            fut = client.call_async(req)
            end = t0 + 10.0
            while not fut.done():
                left = end - time.perf_counter()
                if left <= 0:
                    break
                part.executor.spin_once(timeout_sec=left)
            dt = time.perf_counter() - t0
            if not fut.done():
                timeouts += 1
                client.remove_pending_request(fut)
                graph.raise_if_failed()
                continue
            if k < warmup:
                continue
            st = fut.result().status
            statuses[st] = statuses.get(st, 0) + 1
            rtts.append(dt)
        full = _full_calls(part, client, graph)
        return {"rtt": stats_ms(rtts), "statuses": statuses, "timeouts": timeouts, "full": full,
                "invalid_ok": statuses.get(MapDynamic.Response.STATUS_INVALID_REQUEST, 0) == len(rtts)}
    except Exception:
        print(f"service log tail:\n{graph_log_tail(graph)}")
        raise
    finally:
        graph.stop()
        part.close()


def _full_calls(part, client, graph, calls: int = 3) -> dict:
    """Wall time of whole MapDynamic calls on a 10 s, 100 Hz clip, and of the library call."""
    from retarget_msgs.srv import MapDynamic

    from retarget_ros.dynamic_mapping import map_dynamic, sway_motion
    from retarget_ros.robot_model import RobotModel
    from retarget_ros.ros.messages import robot_motion_msg

    robot = RobotModel.load("g1")
    motion = sway_motion(robot, duration_s=10.0, rate_hz=100.0)
    lib, srv, status = [], [], []
    for _ in range(calls):
        t0 = time.perf_counter()
        map_dynamic(motion, robot)
        lib.append(time.perf_counter() - t0)
        req = MapDynamic.Request()
        req.zmp_method = "projection"
        t0 = time.perf_counter()
        req.motion = robot_motion_msg(motion)
        fut = client.call_async(req)
        while not fut.done() and time.perf_counter() - t0 < 120.0:
            part.executor.spin_once(timeout_sec=1.0)
            graph.raise_if_failed()
        if not fut.done():
            client.remove_pending_request(fut)
            raise TimeoutError("/map_dynamic: no answer to a 10 s clip within 120 s")
        srv.append(time.perf_counter() - t0)
        status.append(int(fut.result().status))
    return {"library_s": min(lib), "service_s": min(srv), "statuses": status, "frames": motion.frame_count}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="300 pings, the short clip, 100 calls")
    ap.add_argument("--pings", type=int, default=None, help="pings at 100 Hz (default 2000; quick 300)")
    ap.add_argument("--calls", type=int, default=None, help="service calls (default 500; quick 100)")
    ap.add_argument("--bag", default=None, help="clip for the frames delay (default cmu_60_01_salsa; quick functional_walk)")
    ap.add_argument("--skip", nargs="*", default=[], choices=["pingpong", "frames", "service"])
    ap.add_argument("--echo", action="store_true", help=argparse.SUPPRESS)
    domain_arg(ap, 72)
    args = ap.parse_args()
    check_domain(args.domain_id)
    if args.echo:
        return echo_main(args.domain_id)
    pings = args.pings or (300 if args.quick else 2000)
    calls = args.calls or (100 if args.quick else 500)
    bag = bag_path(args.bag or ("functional_walk" if args.quick else "cmu_60_01_salsa"))
    dom = lambda i: 70 + (args.domain_id - 70 + i) % 10
    rc = 0

    if "pingpong" not in args.skip:
        print(f"ping-pong: {pings} x {PAYLOAD} float64 at 100 Hz, bench process <-> echo process (domain {dom(0)}) ...", flush=True)
        pp = ping_pong(dom(0), pings)
        print(f"  round trip : {fmt(pp['rtt'])}")
        print(f"  one way    : {fmt(pp['one_way'])}  (RTT/2)")
        print(f"  lost       : {pp['lost']}/{pp['sent']}")
        note = f"{PAYLOAD} float64 at 100 Hz, reliable depth 10, separate processes, RTT/2"
        report("pingpong_oneway_p50", pp["one_way"]["p50"], "ms", note)
        report("pingpong_oneway_p99", pp["one_way"]["p99"], "ms", note)
        report("pingpong_rtt_p50", pp["rtt"]["p50"], "ms", "round trip, one clock")
        report("pingpong_rtt_p99", pp["rtt"]["p99"], "ms", "round trip, one clock")
        report("pingpong_lost", pp["lost"], "msgs", f"of {pp['sent']} (1 s timeout each)")
        rc |= pp["lost"] > 0

    if "frames" not in args.skip:
        print(f"/mocap/frames at 1x, {bag.name}, player process -> bench process (domain {dom(1)}) ...", flush=True)
        fd = frame_delay(dom(1), bag)
        print(f"  delay above the fastest frame: {fmt(fd['excess'])}  ({fd['received']}/{fd['sent']} frames)")
        note = f"{fd['clip']} 1x: receive - replay stamp, minus its minimum (offset estimate); includes player pacing jitter"
        report("frames_delay_above_min_p50", fd["excess"]["p50"], "ms", note)
        report("frames_delay_above_min_p99", fd["excess"]["p99"], "ms", note)

    if "service" not in args.skip:
        print(f"/map_dynamic round trip: {calls} invalid requests, persistent client (domain {dom(2)}) ...", flush=True)
        sv = service_rtt(dom(2), calls)
        print(f"  round trip : {fmt(sv['rtt'])}")
        print(f"  statuses   : {sv['statuses']} (1 = STATUS_INVALID_REQUEST), timeouts {sv['timeouts']}")
        note = "MapDynamic invalid request (STATUS_INVALID_REQUEST), persistent client, spin_once loop, across processes"
        report("map_dynamic_rtt_p50", sv["rtt"]["p50"], "ms", note)
        report("map_dynamic_rtt_p99", sv["rtt"]["p99"], "ms", note)
        full = sv["full"]
        print(f"  10 s clip at 100 Hz ({full['frames']} frames), best of 3: service call {full['service_s']:.3f} s, "
              f"library call {full['library_s']:.3f} s (ratio {full['service_s'] / full['library_s']:.2f}), "
              f"statuses {full['statuses']}")
        note = "G1 sway 10 s at 100 Hz, whole MapDynamic call across processes (best of 3)"
        report("map_dynamic_10s_clip_service_s", full["service_s"], "s", note)
        report("map_dynamic_10s_clip_library_s", full["library_s"], "s", "the same mapping as a library call, this process")
        if not sv["invalid_ok"] or sv["timeouts"]:
            print("  WARNING: not every call was answered with STATUS_INVALID_REQUEST")
            rc = 1
    return int(rc)


if __name__ == "__main__":
    raise SystemExit(main())
