"""Mocap player node: replays a clip (bag or mocap file) at real time or a rate factor.

Publishes /mocap/frames (retarget_msgs/MocapFrame), /mocap/clip (retarget_msgs/ClipInfo:
start, end; latched) and /clock. Services: ~/start, ~/pause, ~/resume (std_srvs/Trigger).
"""

from __future__ import annotations

import threading
import time

from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from retarget_msgs.msg import ClipInfo, MocapFrame
from std_srvs.srv import Trigger

from ..ros.clip_source import CLIP_TOPIC, FRAMES_TOPIC, load_clip
from ..ros.messages import time_msg
from ..ros.node_runner import run_node
from ..ros.qos import LATCHED, STREAM

# Reliable with a deep queue: a subscriber that falls behind for a second still gets every frame.
FRAME_QOS = STREAM
LATCHED_QOS = LATCHED


class MocapPlayer(Node):
    def __init__(self) -> None:
        super().__init__("mocap_player")
        self.declare_parameter("source", "")
        self.declare_parameter("clip_id", "")
        self.declare_parameter("rate", 1.0)
        self.declare_parameter("loop", False)
        self.declare_parameter("start_offset_s", 0.0)
        self.declare_parameter("autostart", True)
        self.declare_parameter("publish_clock", True)
        self.declare_parameter("lead_in_s", 0.5)
        self.declare_parameter("min_subscribers", 0)  # wait for this many readers before playing
        self.declare_parameter("subscriber_timeout_s", 10.0)
        source = self.get_parameter("source").value
        if not source:
            raise ValueError("parameter 'source' (a bag or a .c3d/.bvh/.amc file) is required")
        self.rate_factor = float(self.get_parameter("rate").value)
        if not self.rate_factor > 0:
            raise ValueError(f"parameter 'rate' must be positive, got {self.rate_factor}")
        self.info, self.frames = load_clip(source, self.get_parameter("clip_id").value)
        self.get_logger().info(
            f"clip '{self.info.clip_id}': {len(self.frames)} frames at {self.info.frame_rate_hz:g} Hz from {source}")
        self.frame_pub = self.create_publisher(MocapFrame, FRAMES_TOPIC, FRAME_QOS)
        self.clip_pub = self.create_publisher(ClipInfo, CLIP_TOPIC, LATCHED_QOS)
        self.clock_pub = self.create_publisher(Clock, "/clock", 10) if self.get_parameter("publish_clock").value else None
        self._running = threading.Event()
        self._gate = threading.Lock()  # a frame is sent, or a pause takes effect, never both at once
        self._next_index = 0
        self._stop = threading.Event()
        self._started = False
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/pause", self._on_pause)
        self.create_service(Trigger, "~/resume", self._on_resume)
        self._thread = threading.Thread(target=self._play, daemon=True)
        if self.get_parameter("autostart").value:
            self._begin()

    def _begin(self) -> None:
        self._started = True
        self._running.set()
        self._thread.start()

    def _on_start(self, _req, resp):
        if self._started:
            resp.success, resp.message = False, "already started"
        else:
            self._begin()
            resp.success, resp.message = True, f"playing '{self.info.clip_id}'"
        return resp

    def _on_pause(self, _req, resp):
        # Under the gate: the frame being sent, if any, is out before we answer, and none after.
        with self._gate:
            self._running.clear()
            resp.success, resp.message = True, f"paused at frame {self._next_index}"
        return resp

    def _on_resume(self, _req, resp):
        self._running.set()
        resp.success, resp.message = True, "resumed"
        return resp

    def _play(self) -> None:
        rate_hz = self.info.frame_rate_hz
        first = int(round(float(self.get_parameter("start_offset_s").value) * rate_hz))
        if not 0 <= first < len(self.frames):
            self.get_logger().error(f"start_offset_s is outside the clip (0..{len(self.frames) / rate_hz:.2f} s)")
            return
        loop = bool(self.get_parameter("loop").value)
        self._wait_clip_topic_matched()
        lap = 0
        base_id = self.info.clip_id  # each lap is announced as base_id#lap
        # Sim time runs on across laps so that /clock never goes backwards.
        sim_t0 = float(self.get_parameter("lead_in_s").value)
        while not self._stop.is_set():
            clip_id = base_id if lap == 0 else f"{base_id}#{lap}"
            self._announce(ClipInfo.EVENT_START, clip_id, sim_t0)
            wall_t0 = time.monotonic()
            paused_total = 0.0
            for k, frame in enumerate(self.frames[first:]):
                while True:
                    due = wall_t0 + paused_total + k / (rate_hz * self.rate_factor)
                    delay = due - time.monotonic()
                    if delay > 0 and self._stop.wait(delay):  # pacing, not synchronisation
                        return
                    with self._gate:
                        sent = self._running.is_set()
                        if sent:
                            stamp = time_msg(sim_t0 + k / rate_hz)
                            if self.clock_pub is not None:
                                self.clock_pub.publish(Clock(clock=stamp))
                            frame.header.stamp = stamp
                            frame.clip_id = clip_id
                            self.frame_pub.publish(frame)
                            self._next_index = frame.frame_index + 1
                    if sent:
                        break
                    t_pause = time.monotonic()
                    while not self._running.wait(0.1):
                        if self._stop.is_set():
                            return
                    paused_total += time.monotonic() - t_pause
            sim_t0 += (len(self.frames) - first) / rate_hz
            self._announce(ClipInfo.EVENT_END, clip_id, sim_t0)
            self.get_logger().info(f"clip '{clip_id}' ended ({len(self.frames) - first} frames)")
            lap += 1
            if not loop:
                return

    def _wait_clip_topic_matched(self) -> None:
        """Frames are volatile: a subscriber not matched yet misses them. Wait (bounded) until
        ``min_subscribers`` readers are matched on both topics, and until everyone who gets frames
        also gets clip events (each reader discovers our two writers separately).
        rclpy has no event for matching: look every 20 ms."""
        wanted = int(self.get_parameter("min_subscribers").value)
        deadline = time.monotonic() + float(self.get_parameter("subscriber_timeout_s").value)

        def matched() -> bool:
            frames, clips = self.frame_pub.get_subscription_count(), self.clip_pub.get_subscription_count()
            return frames >= wanted and clips >= max(wanted, frames)

        while not matched() and time.monotonic() < deadline and not self._stop.wait(0.02):
            pass
        if not matched():
            self.get_logger().warning(f"starting with {self.frame_pub.get_subscription_count()} frame subscribers "
                                      f"matched (wanted {wanted})")

    def _announce(self, event: int, clip_id: str, stamp_s: float) -> None:
        self.info.event = event
        self.info.clip_id = clip_id
        self.info.header.stamp = time_msg(stamp_s)
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=self.info.header.stamp))
        self.clip_pub.publish(self.info)
        if event == ClipInfo.EVENT_START:
            # Subscribers hold the START before the first frame is sent, so they see a new take
            # begin before its frames (each node handles the clip topic ahead of the frames).
            self.clip_pub.wait_for_all_acked(Duration(seconds=5.0))

    def close(self) -> None:
        self._stop.set()
        self._running.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)


def main(args=None) -> int:
    return run_node(MocapPlayer, args)


if __name__ == "__main__":
    raise SystemExit(main())
