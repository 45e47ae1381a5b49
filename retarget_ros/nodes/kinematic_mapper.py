"""Kinematic mapper node (paper Sec. III).

Subscribes /mocap/clip, /mocap/frames and /human/zmp; publishes a live preview on
/robot/preview_joint_states; at the end of a clip maps the whole clip, publishes
/kinematic_motion, calls the dynamic-mapping service and publishes /stable_motion.
"""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import numpy as np
from geometry_msgs.msg import PointStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from retarget_msgs.msg import ClipInfo, MocapFrame, RobotMotion as RobotMotionMsg
from retarget_msgs.srv import MapDynamic
from sensor_msgs.msg import JointState

from ..errors import RetargetError
from ..human_skeleton import HumanLandmarks
from ..kinematic_mapping import KinematicOptions, map_kinematic
from ..presets import load_preset
from ..pipeline import estimate_human_zmp
from ..robot_model import RobotModel
from ..ros.dynamic_mapping_client import DynamicMappingClient, ServiceTimeout, ServiceUnavailable
from ..ros.messages import MocapFrameBuffer, robot_motion_msg
from ..ros.metrics_topic import metrics_message, metrics_publisher
from ..ros.node_runner import run_node
from ..ros.qos import LATCHED, PREVIEW, STREAM
from ..zmp_trajectory import ZmpTrajectory


class KinematicMapper(Node):
    def __init__(self) -> None:
        super().__init__("kinematic_mapper")
        self.declare_parameter("robot", "g1")
        self.declare_parameter("rate_hz", 100.0)
        self.declare_parameter("preview_rate_hz", 5.0)
        self.declare_parameter("preview_window_s", 0.6)
        self.declare_parameter("call_dynamic_mapping", True)
        self.declare_parameter("zmp_method", "projection")
        self.declare_parameter("service_timeout_s", 120.0)
        self.declare_parameter("human_params", "")
        self.declare_parameter("end_grace_s", 5.0)
        self.declare_parameter("preset", "")  # config/presets/NAME.yaml: lower-body options for this kind of clip
        self.robot = RobotModel.load(self.get_parameter("robot").value)
        self.options = KinematicOptions()
        if self.get_parameter("preset").value:
            self.options = load_preset(self.get_parameter("preset").value).kinematic_options(self.options)
        self.buffer = MocapFrameBuffer()
        self.zmp_by_stamp: dict[int, tuple[float, float]] = {}
        self.lock = threading.Lock()
        # One mapping at a time: the robot model's chains cache their kinematics, so a preview
        # mapped beside the clip's mapping changed the clip's arm angles (by up to 3e-5 rad, and two
        # replays of a bag then differed). A preview is skipped while the clip maps.
        self.mapping_lock = threading.Lock()
        data = MutuallyExclusiveCallbackGroup()
        self.clip_sub = self.create_subscription(ClipInfo, "/mocap/clip", self._on_clip, LATCHED, callback_group=data)
        self.create_subscription(MocapFrame, "/mocap/frames", self._on_frame, STREAM, callback_group=data)
        self.create_subscription(PointStamped, "/human/zmp", self._on_zmp, STREAM, callback_group=data)
        self.preview_pub = self.create_publisher(JointState, "/robot/preview_joint_states", PREVIEW)
        self.kin_pub = self.create_publisher(RobotMotionMsg, "/kinematic_motion", LATCHED)
        self.stable_pub = self.create_publisher(RobotMotionMsg, "/stable_motion", LATCHED)
        self.metrics_pub = metrics_publisher(self)
        self.client = DynamicMappingClient(self, callback_group=ReentrantCallbackGroup())
        self._last_preview = 0.0
        self._end_info: ClipInfo | None = None  # END seen, frames still in flight
        self._end_time = 0.0
        self._last_frame_time = time.monotonic()
        self._last_zmp_time = 0.0
        self._preview_request = None
        self._preview_wake = threading.Event()
        self._stopping = False
        self._preview_thread = threading.Thread(target=self._preview_worker, daemon=True, name="preview")
        self._preview_thread.start()
        # Steady clock: the replay's /clock stops at the clip's end, this must not.
        self.create_timer(0.2, self._check_end, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"mapping onto '{self.robot.name}' ({len(self.robot.joint_names)} joints)")

    # --- inputs ----------------------------------------------------------------------------
    def _on_clip(self, info: ClipInfo) -> None:
        if info.event == ClipInfo.EVENT_START:
            with self.lock:
                if self.buffer.info is None and self.buffer.clip_id == info.clip_id:
                    self.buffer.info = info  # its first frames overtook the START: keep them
                else:
                    self.buffer.reset(info)
                    self.zmp_by_stamp.clear()
            self.get_logger().info(f"clip '{info.clip_id}' started: {info.frame_count} frames at {info.frame_rate_hz:g} Hz")
        elif info.event == ClipInfo.EVENT_END:
            # The END event can overtake frames still queued on the other topic: map once all
            # frames are in, or when none has come for end_grace_s.
            with self.lock:
                self._end_info = info
                self._end_time = time.monotonic()
            self._check_end()

    def _check_end(self) -> None:
        with self.lock:
            info = self._end_info
            if info is None or self.buffer.info is None or self.buffer.info.clip_id != info.clip_id:
                return
            # every frame, and the estimator's ZMP of every frame (its last ones follow the END)
            complete = len(self.buffer) >= info.frame_count and all(
                _ns_s(s) in self.zmp_by_stamp for s in self.buffer.stamps)
            # Quiet since END and since the last frame or ZMP: what is missing is not coming.
            quiet = time.monotonic() - max(self._last_frame_time, self._last_zmp_time, self._end_time)
            stalled = quiet > float(self.get_parameter("end_grace_s").value)
            if not (complete or stalled):
                return
            self._end_info = None
            buffer, self.buffer = self.buffer, MocapFrameBuffer()
            zmp = dict(self.zmp_by_stamp)
        # The whole-clip work runs beside the executor so topics keep flowing meanwhile.
        threading.Thread(target=self._map_clip, args=(info, buffer, zmp), daemon=True).start()

    def _take_pending_clip_events(self) -> None:
        """Handle clip events already delivered but not yet dispatched, before a frame: the
        executor does not order callbacks across topics, and a take's START must come first."""
        while True:
            with self.clip_sub.handle:
                taken = self.clip_sub.handle.take_message(ClipInfo, False)
            if taken is None:
                return
            self._on_clip(taken[0])

    def _on_frame(self, msg: MocapFrame) -> None:
        self._take_pending_clip_events()
        with self.lock:
            if not self.buffer.continues(msg):
                # A new take (another clip, or the same one restarted): begin its buffer now,
                # its START (on another topic) may still be on the way.
                if len(self.buffer):
                    self.get_logger().info(f"new take of '{msg.clip_id}' from frame {msg.frame_index}; "
                                           f"dropping {len(self.buffer)} frames of the unfinished one")
                self.buffer = MocapFrameBuffer()
                self.buffer.reset(clip_id=msg.clip_id)
                self.zmp_by_stamp.clear()
            try:
                self.buffer.add(msg)
            except ValueError as exc:
                self.get_logger().error(str(exc))
                return
            self._last_frame_time = time.monotonic()
            done = self._end_info is not None and len(self.buffer) >= self._end_info.frame_count
        if done:
            self._check_end()
            return
        rate = float(self.get_parameter("preview_rate_hz").value)
        now = time.monotonic()
        if rate > 0 and now - self._last_preview >= 1.0 / rate:
            self._last_preview = now
            self._preview_request = msg
            self._preview_wake.set()

    def _on_zmp(self, msg: PointStamped) -> None:
        with self.lock:
            self.zmp_by_stamp[_ns(msg.header.stamp)] = (msg.point.x, msg.point.y)
            self._last_zmp_time = time.monotonic()
            ending = self._end_info is not None
        if ending:
            self._check_end()

    # --- live preview ------------------------------------------------------------------------
    def _preview_worker(self) -> None:
        """Maps the latest short window in its own thread: frame intake never waits for it, and
        requests that come while it is busy are dropped (a preview only needs the newest)."""
        while True:
            self._preview_wake.wait()
            self._preview_wake.clear()
            if self._stopping:
                return
            msg, self._preview_request = self._preview_request, None
            if msg is not None:
                self._preview(msg)

    def destroy_node(self) -> None:
        """The preview thread ends with the node (a node made in a process that goes on, such as a
        test's, must not leave it waiting forever)."""
        self._stopping = True
        self._preview_wake.set()
        self._preview_thread.join()
        super().destroy_node()

    def _preview(self, last: MocapFrame) -> None:
        with self.lock:
            if self.buffer.info is None:
                return
            window = int(float(self.get_parameter("preview_window_s").value) * (self.buffer.info.frame_rate_hz or 100))
            if len(self.buffer) < max(window, 10):
                return
            part = MocapFrameBuffer()
            part.reset(self.buffer.info)
            part.point_names, part.kind = self.buffer.point_names, self.buffer.kind
            part.frames, part.stamps = self.buffer.frames[-window:], self.buffer.stamps[-window:]
            part.cops = self.buffer.cops[-window:]
        if not self.mapping_lock.acquire(blocking=False):
            return  # the clip is being mapped: its result comes next
        try:
            motion = part.motion()
            landmarks = HumanLandmarks.from_motion(motion)
            zmp = np.column_stack([landmarks.point("pelvis")[:, :2]])  # preview only: pelvis projection as ZMP
            result = map_kinematic(landmarks, self.robot, ZmpTrajectory(zmp, motion.rate_hz, "preview"),
                                   KinematicOptions(verify=False))
        except (RetargetError, ValueError) as exc:
            self.get_logger().debug(f"preview skipped: {exc}")
            return
        finally:
            self.mapping_lock.release()
        js = JointState(name=list(self.robot.joint_names), position=result.motion.q_joints[-1].tolist())
        js.header.stamp = last.header.stamp
        self.preview_pub.publish(js)

    # --- whole clip ----------------------------------------------------------------------------
    def _map_clip(self, info: ClipInfo, buffer: MocapFrameBuffer, zmp_by_stamp: dict) -> None:
        log = self.get_logger()
        clip = info.clip_id
        if len(buffer) == 0:
            log.error(f"clip '{clip}' ended with no frames received")
            return
        if len(buffer) != info.frame_count:
            log.warning(f"clip '{clip}': received {len(buffer)} of {info.frame_count} frames")
        t0 = time.perf_counter()
        try:
            motion = buffer.motion()
            landmarks = HumanLandmarks.from_motion(motion)
            human_zmp = self._human_zmp(buffer, zmp_by_stamp, landmarks, motion)
            t1 = time.perf_counter()
            with self.mapping_lock:  # waits for a preview still running
                kin = map_kinematic(landmarks, self.robot, human_zmp,
                                    replace(self.options, rate_hz=float(self.get_parameter("rate_hz").value) or None,
                                            clip=clip))
        except RetargetError as exc:
            log.error(f"clip '{clip}' cannot be mapped: {exc}")
            self.metrics_pub.publish(metrics_message("kinematic_mapping", clip, {"error": str(exc)}))
            return
        kin.motion.clip = clip
        t2 = time.perf_counter()
        log.info(f"clip '{clip}' kinematically mapped: {kin.report.summary()}")
        self.kin_pub.publish(robot_motion_msg(kin.motion))
        report = kin.report.as_dict()
        report["timing_s"] = {"landmarks_and_zmp": t1 - t0, "kinematic_mapping": t2 - t1}
        self.metrics_pub.publish(metrics_message("kinematic_mapping", clip, report))
        if not self.get_parameter("call_dynamic_mapping").value:
            return
        method = str(self.get_parameter("zmp_method").value)
        try:
            t3 = time.perf_counter()
            resp = self.client.call(kin.motion, zmp_method=method, timeout_s=float(self.get_parameter("service_timeout_s").value))
        except (ServiceUnavailable, ServiceTimeout) as exc:
            log.error(f"clip '{clip}': dynamic mapping failed: {exc}")
            self.metrics_pub.publish(metrics_message("dynamic_mapping", clip, {"error": str(exc)}))
            return
        fields = {k: getattr(resp, k) for k in ("status", "message", "iterations", "zmp_min_margin_m",
                                                 "zmp_in_support_fraction", "zmp_rms_error_m",
                                                 "pelvis_rms_to_scaled_actor_m", "solve_time_s")}
        fields["pelvis_change_m"] = list(resp.pelvis_change_m)
        fields["round_trip_s"] = time.perf_counter() - t3
        self.metrics_pub.publish(metrics_message("dynamic_mapping", clip, fields))
        if resp.status not in (MapDynamic.Response.STATUS_OK, MapDynamic.Response.STATUS_NOT_CONVERGED):
            log.error(f"clip '{clip}': dynamic mapping refused: {resp.message}")
            return
        log.info(f"clip '{clip}' dynamically mapped: {resp.message}")
        self.stable_pub.publish(resp.motion)

    def _human_zmp(self, buffer, zmp_by_stamp, landmarks, motion) -> ZmpTrajectory:
        """The estimator's /human/zmp aligned to the frames; computed here if the topic was silent."""
        xy = np.array([zmp_by_stamp.get(_ns_s(s), (np.nan, np.nan)) for s in buffer.stamps], float)
        have = np.isfinite(xy[:, 0])
        if have.mean() < 0.5:
            self.get_logger().warning(f"/human/zmp covered {100 * have.mean():.0f}% of the frames; "
                                      "estimating the human ZMP here from the simplified human model")
            return estimate_human_zmp(landmarks, motion, self.get_parameter("human_params").value or None)
        idx = np.arange(len(xy))
        for k in range(2):
            xy[:, k] = np.interp(idx, idx[have], xy[have, k])
        return ZmpTrajectory(xy, motion.rate_hz, "human-model")


# Frames and ZMP samples are matched on their stamps, keyed in microseconds (float seconds lose ns).
def _ns(stamp) -> int:
    return int(round((stamp.sec * 1_000_000_000 + stamp.nanosec) / 1000))


def _ns_s(seconds: float) -> int:
    return int(round(seconds * 1e6))


def main(args=None) -> int:
    return run_node(KinematicMapper, args, executor_threads=3)


if __name__ == "__main__":
    raise SystemExit(main())
