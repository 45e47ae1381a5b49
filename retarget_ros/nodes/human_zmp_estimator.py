"""Human-ZMP estimator node (paper Sec. II): the simplified human model's ZMP without force plates.

Subscribes /mocap/frames and /mocap/clip; publishes /human/zmp and /human/com
(geometry_msgs/PointStamped, stamped with the frame they belong to: the differentiation window
delays them by a few frames), /human/force_plate_zmp when the clip has plates, and the actor as
/visualization/human (MarkerArray).
"""

from __future__ import annotations

import threading
import time
from collections import deque

import numpy as np
from geometry_msgs.msg import PointStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from retarget_msgs.msg import ClipInfo, MocapFrame
from visualization_msgs.msg import MarkerArray

from ..errors import RetargetError
from ..human_model import DEFAULT_CUTOFF_HZ, HumanModelParams, StreamingZmpEstimator
from ..human_skeleton import HumanLandmarks
from ..motion import MocapMotion
from ..ros.messages import points_array, time_msg, to_seconds
from ..ros.metrics_topic import metrics_message, metrics_publisher
from ..ros.node_runner import run_node
from ..ros.qos import LATCHED, PREVIEW, STREAM
from ..ros.skeleton_markers import stick_figure


# Frames held while their clip's START is awaited (a few seconds of mocap at most).
MAX_PENDING = 2000
END_GRACE_S = 3.0


class HumanZmpEstimator(Node):
    def __init__(self) -> None:
        super().__init__("human_zmp_estimator")
        self.declare_parameter("human_params", "")
        self.declare_parameter("filter_cutoff_hz", DEFAULT_CUTOFF_HZ)
        self.declare_parameter("batch_period_s", 0.03)
        self.declare_parameter("visualization_rate_hz", 30.0)
        # s of the clip's first frames that fix its constants (floor, pelvis correction, heel offsets)
        self.declare_parameter("calibration_s", 1.0)
        self.params_file = self.get_parameter("human_params").value or None
        self.fitted = None
        if self.params_file:
            from ..human_fit import load_human_params

            self.fitted = load_human_params(self.params_file)
        self.zmp_pub = self.create_publisher(PointStamped, "/human/zmp", STREAM)
        self.com_pub = self.create_publisher(PointStamped, "/human/com", STREAM)
        self.plate_pub = self.create_publisher(PointStamped, "/human/force_plate_zmp", STREAM)
        self.viz_pub = self.create_publisher(MarkerArray, "/visualization/human", PREVIEW)
        self.metrics_pub = metrics_publisher(self)
        self.create_subscription(ClipInfo, "/mocap/clip", self._on_clip, LATCHED)
        self.create_subscription(MocapFrame, "/mocap/frames", self._on_frame, STREAM)
        self.pending: deque[MocapFrame] = deque()
        self.lock = threading.Lock()
        self.info: ClipInfo | None = None
        self.estimator: StreamingZmpEstimator | None = None
        self.calibration = None
        self.ground_z = 0.0
        self._end_info: ClipInfo | None = None
        self._end_seen = 0.0
        self._reset_stats()
        # Wall-clock timer: it must keep draining after the replay clock stops at the clip's end.
        self.create_timer(float(self.get_parameter("batch_period_s").value), self._drain,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._last_viz = 0.0
        self.get_logger().info("human model: " + (f"fitted ({self.params_file})" if self.fitted else "anthropometric defaults"))

    def _reset_stats(self) -> None:
        self.frames_in = 0
        self.zmp_out = 0
        self.busy_s = 0.0

    def _on_clip(self, info: ClipInfo) -> None:
        if info.event == ClipInfo.EVENT_START:
            self._drain()
            self._report_end(force=True)  # the previous clip's figures, before they are reset
            with self.lock:
                self.info = info
                self.estimator = None
                self.calibration = None
                # Frames of this clip may have overtaken its START on the other topic: keep them.
                kept = [m for m in self.pending if m.clip_id == info.clip_id]
                self.pending = deque(kept)
                self._reset_stats()
                self.frames_in = len(kept)
        elif info.event == ClipInfo.EVENT_END and self.info is not None and info.clip_id == self.info.clip_id:
            # END may overtake the clip's last frames: report once they are in (or after a grace).
            self._end_info, self._end_seen = info, time.monotonic()
            self._drain()

    def _report_end(self, force: bool = False) -> None:
        info = self._end_info
        if info is None:
            return
        if not force and self.frames_in < info.frame_count and time.monotonic() - self._end_seen < END_GRACE_S:
            return
        self._end_info = None
        if self.estimator is not None:
            self._publish(self.estimator.flush())  # the clip's last frames, once all of them are in
        self.metrics_pub.publish(metrics_message("human_zmp", info.clip_id, {
            "frames_in": self.frames_in, "frame_count": info.frame_count, "zmp_out": self.zmp_out,
            "latency_frames": self.estimator.latency_frames if self.estimator else None,
            "cpu_s_per_frame": self.busy_s / max(self.frames_in, 1)}))

    def _on_frame(self, msg: MocapFrame) -> None:
        with self.lock:
            self.pending.append(msg)  # frames of a clip not started yet wait for its START
            if len(self.pending) > MAX_PENDING:
                self.pending.popleft()
            if self.info is not None and msg.clip_id == self.info.clip_id:
                self.frames_in += 1
        if msg.plates and np.isfinite(msg.net_center_of_pressure.x):
            self.plate_pub.publish(PointStamped(header=msg.header, point=msg.net_center_of_pressure))

    def _drain(self) -> None:
        calibration_frames = max(1, int(round(float(self.get_parameter("calibration_s").value) * (
            self.info.frame_rate_hz if self.info is not None else 1.0))))
        with self.lock:
            info = self.info
            if info is None:
                return
            batch = [m for m in self.pending if m.clip_id == info.clip_id]
            if self.calibration is None and len(batch) < calibration_frames and self._end_info is None:
                return  # the clip constants wait for their frames (a timer batch's size is timing)
            self.pending = deque(m for m in self.pending if m.clip_id != info.clip_id)
        if not batch:
            self._report_end()
            return
        t0 = time.perf_counter()
        names = list(batch[0].point_names)
        positions = np.stack([points_array(m.points) for m in batch])

        def motion_of(rows) -> MocapMotion:
            return MocapMotion(names, rows, info.frame_rate_hz, batch[0].kind, info.source_file, info.terms,
                               _finite_or_none(info.subject_mass_kg), _finite_or_none(info.subject_height_m))

        try:
            # Clip constants (floor, pelvis correction, heel offsets) come from the clip's first
            # calibration_s, whatever the batches (a replay is then estimated the same every run),
            # and later batches continue the same landmarks instead of re-estimating them.
            if self.calibration is None:
                first = HumanLandmarks.from_motion(motion_of(positions[:calibration_frames]))
                self.calibration = first.extras.get("calibration")
            landmarks = HumanLandmarks.from_motion(motion_of(positions), calibration=self.calibration)
        except RetargetError as exc:
            self.get_logger().error(f"clip '{info.clip_id}': {exc}", throttle_duration_sec=5.0)
            return
        if self.estimator is None:
            params = (self.fitted.rescaled(landmarks.height_m, landmarks.mass_kg) if self.fitted is not None
                      else HumanModelParams.default(landmarks.height_m, landmarks.mass_kg))
            self.estimator = StreamingZmpEstimator(params, landmarks.mass_kg, rate_hz=info.frame_rate_hz,
                                                   cutoff_hz=float(self.get_parameter("filter_cutoff_hz").value),
                                                   ground_z=landmarks.ground_z, height_m=landmarks.height_m)
        self.ground_z = landmarks.ground_z
        for i, msg in enumerate(batch):
            self._publish(self.estimator.push_all(landmarks.frame(i), to_seconds(msg.header.stamp)))
        self.busy_s += time.perf_counter() - t0
        self._visualize(batch[-1], positions[-1], info)
        self._report_end()

    def _publish(self, outputs) -> None:
        """/human/zmp and /human/com of each output, stamped with the frame it belongs to (an earlier
        one: the differentiation window's centre, or a clip edge)."""
        for t, zmp, com in outputs:
            stamp = time_msg(t)
            self.zmp_pub.publish(_point(stamp, (zmp[0], zmp[1], self.ground_z)))
            self.com_pub.publish(_point(stamp, com))
            self.zmp_out += 1

    def _visualize(self, msg: MocapFrame, points: np.ndarray, info: ClipInfo) -> None:
        rate = float(self.get_parameter("visualization_rate_hz").value)
        now = time.monotonic()
        if rate <= 0 or now - self._last_viz < 1.0 / rate:
            return
        self._last_viz = now
        bones = list(zip(info.bone_parent, info.bone_child))
        self.viz_pub.publish(stick_figure(points, bones, msg.header.stamp, "human"))


def _point(stamp, xyz) -> PointStamped:
    msg = PointStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = "world"
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in xyz)
    return msg


def _finite_or_none(v: float):
    return float(v) if np.isfinite(v) else None


def main(args=None) -> int:
    return run_node(HumanZmpEstimator, args)


if __name__ == "__main__":
    raise SystemExit(main())
