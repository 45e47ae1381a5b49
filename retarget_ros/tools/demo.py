"""``retarget-ros demo``: the main job. All six nodes as separate processes, a bundled clip
replayed through them, the robot performing it in MuJoCo, every topic recorded to an mcap bag,
then a report folder: figures, an image strip, metrics.json and a printed summary."""

from __future__ import annotations

import json
import shutil
import threading
import time
from pathlib import Path

from ..config import PACKAGE_ROOT
from ..graph_spec import graph_nodes
from .. import stop_request
from ..orchestrator import Graph, NodeDied
from .graph_probe import GraphProbe

# The first 5 s of the CMU modern dance: G1 performs it without falling (the whole 9.4 s clip
# it does not yet; pass bags/cmu_05_02_modern_dance to see that).
DEFAULT_CLIP = PACKAGE_ROOT / "bags" / "cmu_05_02_modern_dance_5s"


class Progress:
    """Stage events from the graph, printed as they come and kept for the report."""

    def __init__(self) -> None:
        self.metrics: dict[str, dict] = {}
        self.clip_ended = threading.Event()
        self.performance_ended = threading.Event()
        self.failed = threading.Event()
        self.failure = ""
        self.t0 = time.monotonic()
        self.stamps: dict[str, float] = {}

    def say(self, text: str) -> None:
        print(f"[demo {time.monotonic() - self.t0:6.1f} s] {text}", flush=True)

    def mark(self, name: str) -> None:
        self.stamps[name] = time.monotonic() - self.t0

    def on_clip(self, msg) -> None:
        from retarget_msgs.msg import ClipInfo

        if msg.event == ClipInfo.EVENT_START:
            self.mark("replay_start")
            self.say(f"replaying '{msg.clip_id}': {msg.frame_count} frames at {msg.frame_rate_hz:g} Hz")
        elif msg.event == ClipInfo.EVENT_END:
            self.mark("replay_end")
            self.say(f"replay of '{msg.clip_id}' done; kinematic and dynamic mapping follow")
            self.clip_ended.set()

    def on_performance(self, msg) -> None:
        from retarget_msgs.msg import ClipInfo

        if msg.event == ClipInfo.EVENT_START:
            self.mark("performance_start")
            self.say(f"robot performing '{msg.clip_id}' in MuJoCo ({msg.frame_count} frames)")
        elif msg.event == ClipInfo.EVENT_END:
            self.mark("performance_end")
            self.performance_ended.set()

    def on_metrics(self, msg) -> None:
        from ..ros.metrics_topic import parse_metrics

        m = parse_metrics(msg.data)
        self.metrics[m["stage"]] = m["metrics"]
        self.mark(m["stage"])
        if "error" in m["metrics"]:
            self.failure = f"{m['stage']}: {m['metrics']['error']}"
            self.failed.set()
        elif m["stage"] == "kinematic_mapping":
            self.say(f"kinematic mapping: {m['metrics']['frames']} frames, {m['metrics']['position_limit_violations']} "
                     f"position / {m['metrics']['velocity_limit_violations']} velocity limit violations")
        elif m["stage"] == "dynamic_mapping":
            self.say(f"dynamic mapping: {m['metrics']['message']}")
            if m["metrics"]["status"] not in (0, 2):
                self.failure = f"dynamic mapping: {m['metrics']['message']}"
                self.failed.set()
        elif m["stage"] == "performance":
            fell = m["metrics"]["fell"]
            self.say("performance: " + (f"FELL ({m['metrics']['fall_reason']})" if fell else "no fall") +
                     f", ZMP inside support {100 * m['metrics']['zmp_in_support_fraction']:.1f}%")


def run_demo(args) -> int:
    from retarget_msgs.msg import RobotMotion as RobotMotionMsg
    from std_msgs.msg import String

    from ..bagio import BagWriter
    from ..ros.metrics_topic import TOPIC as METRICS_TOPIC
    from ..ros.qos import LATCHED
    from .bag import record_topics

    source = Path(args.source) if args.source else DEFAULT_CLIP
    out = Path(args.output)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    nodes = graph_nodes(None, source=str(source), robot=args.robot, preset=getattr(args, "preset", None),
                        overrides={"mocap_player": {"rate": args.rate, "autostart": False}})
    # Replay convention: the player's /clock drives every node's ROS time (use_sim_time).
    graph = Graph(nodes, domain_id=args.domain_id, use_sim_time=True, log_dir=out / "logs")
    stop_request.install()
    progress = Progress()
    progress.say(f"{len(nodes)} nodes on ROS domain {graph.domain_id} (localhost only), clip {source}, robot {args.robot}")
    probe = recorder = writer = None
    code = 0
    nakaoka = {}
    try:
        graph.start()
        probe = GraphProbe(graph.domain_id, name="retarget_demo", threads=3)
        graph.wait_ready(timeout=90, probe=probe)
        progress.mark("ready")
        progress.say("all nodes discoverable")
        writer = BagWriter(out / "run_bag", storage="mcap", metadata={"clip": str(source), "robot": args.robot}).open()
        recorder = record_topics(probe.node, writer, None)
        probe.watch_clip_events("/mocap/clip", progress.on_clip)
        probe.watch_clip_events("/performance/clip", progress.on_performance)
        probe.node.create_subscription(String, METRICS_TOPIC, progress.on_metrics, LATCHED)
        kinematic: list = []
        probe.node.create_subscription(RobotMotionMsg, "/kinematic_motion", kinematic.append, LATCHED)
        nakaoka_pub = probe.node.create_publisher(RobotMotionMsg, "/stable_motion_nakaoka", LATCHED)
        # The recorder subscribes as topics appear; give it the graph's topics before data flows.
        _wait_for_topics(recorder, ["/mocap/frames", "/mocap/clip", "/robot/joint_states"], 10.0)
        probe.call_trigger("/mocap_player/start")

        def finished() -> bool:
            return progress.performance_ended.is_set() or progress.failed.is_set()

        graph.wait(until=finished, timeout=args.timeout)
        if progress.failed.is_set():
            raise RuntimeError(progress.failure)
        # Fig. 7 baseline: this process calls the dynamic-mapping service like any other node would.
        if kinematic:
            nakaoka = _call_nakaoka(probe, kinematic[-1], nakaoka_pub)
            progress.say(f"Nakaoka baseline from /map_dynamic: {nakaoka.get('message', '')}")
        _drain(recorder)
    except NodeDied as exc:
        progress.say(f"error: {exc}; stopping the graph")
        code = 3
    except TimeoutError as exc:
        progress.say(f"error: {exc}")
        code = 4
    except RuntimeError as exc:
        progress.say(f"error: {exc}")
        code = 5
    except KeyboardInterrupt:
        progress.say("interrupted: stopping the graph")
        code = 130
    finally:
        if recorder is not None:
            recorder.stop()
        if writer is not None:
            writer.close()
        if probe is not None:
            probe.close(destroy_participant=not graph.killed_nodes())
        codes = graph.stop()
        progress.say("stopped: " + ", ".join(f"{n} ({c})" for n, c in codes.items()))
        if graph.slow_stops():
            progress.say(f"slow to stop: {graph.slow_stops()}")
    progress.mark("graph_stopped")
    (out / "stage_metrics.json").write_text(json.dumps(progress.metrics, indent=2, default=str))
    if code != 0:
        progress.say(f"the output bag {out / 'run_bag'} holds everything recorded until the stop")
        return code
    progress.say("writing the report")
    from ..ros.run_report import build_report

    t = time.monotonic()
    metrics = build_report(out / "run_bag", out, args.robot, progress.metrics, progress.stamps, nakaoka,
                           render=not args.no_video, say=progress.say)
    metrics["timings_s"]["report"] = time.monotonic() - t
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=str))
    print_summary(metrics, out)
    return 0 if not metrics.get("fell") else 6


def _wait_for_topics(recorder, topics, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while any(t not in recorder.subscribed for t in topics) and time.monotonic() < deadline:
        recorder.poll()
        stop_request.pause(0.05)


def _drain(recorder, quiet_s: float = 0.5, timeout_s: float = 5.0) -> None:
    """Let in-flight messages reach the bag: until nothing arrived for quiet_s (bounded)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and time.monotonic() - recorder.last_message_time < quiet_s:
        stop_request.pause(0.1)


def _call_nakaoka(probe, kinematic_msg, publisher) -> dict:
    from retarget_msgs.srv import MapDynamic

    client = probe.node.create_client(MapDynamic, "/map_dynamic")
    if not probe.wait_for_service(client, 10):
        return {"message": "service unavailable"}
    req = MapDynamic.Request(motion=kinematic_msg, zmp_method="nakaoka")
    resp = probe.wait_future(client.call_async(req), 300, "/map_dynamic")
    if resp.status in (MapDynamic.Response.STATUS_OK, MapDynamic.Response.STATUS_NOT_CONVERGED):
        publisher.publish(resp.motion)
    return {"status": int(resp.status), "message": resp.message,
            "pelvis_rms_to_scaled_actor_m": resp.pelvis_rms_to_scaled_actor_m, "iterations": int(resp.iterations)}


SUMMARY_ROWS = [
    ("clip", "{}"), ("robot", "{}"), ("frames", "{}"), ("duration_s", "{:.2f} s"), ("fell", "{}"),
    # performed (measured in the simulator) first, then the plan's multibody ZMP
    ("zmp_in_support_fraction", "{:.3f}"), ("measured_zmp_min_margin_m", "{:.4f} m"), ("zmp_rms_error_m", "{:.4f} m"),
    ("planned_zmp_in_support_fraction", "{:.3f}"), ("planned_zmp_min_margin_m", "{:.4f} m"),
    ("pelvis_rms_to_scaled_actor_m", "{:.4f} m"), ("pelvis_rms_to_scaled_actor_nakaoka_m", "{:.4f} m"),
    ("joint_limit_violations", "{}"), ("joint_velocity_violations", "{}"), ("stance_foot_slide_max_m", "{:.4f} m"),
]


def print_summary(metrics: dict, out: Path) -> None:
    print("\n" + "metric".ljust(40) + "value")
    print("-" * 60)
    for key, fmt in SUMMARY_ROWS:
        value = metrics.get(key)
        try:
            text = fmt.format(value) if value is not None else "n/a"
        except (ValueError, TypeError):
            text = str(value)
        print(key.ljust(40) + text)
    windows = metrics.get("planned_zmp_outside_windows") or []
    if windows:
        print(f"planned ZMP outside the support in {len(windows)} windows (metrics.json planned_zmp_outside_windows):")
        from ..plan_windows import OutsideWindow, worst_windows

        for w in worst_windows([OutsideWindow(**w) for w in windows], 3):
            print(f"  {w.describe()}")
    for stage, seconds in metrics.get("timings_s", {}).items():
        print(f"time: {stage}".ljust(40) + f"{seconds:.1f} s")
    print(f"\nreport: {out} (metrics.json, figures, strip.png, run_bag/)", flush=True)
