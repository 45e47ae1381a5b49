"""Write a MocapMotion into an mcap bag that the mocap player replays exactly."""

from __future__ import annotations

from pathlib import Path

from rclpy.serialization import serialize_message
from retarget_msgs.msg import ClipInfo

from ..motion import MocapMotion
from .clip_source import CLIP_TOPIC, FRAMES_TOPIC
from .messages import clip_info_msg, mocap_frame_msgs


def write_motion_bag(motion: MocapMotion, output: str | Path, clip_id: str, storage: str = "mcap") -> Path:
    from ..bagio import BagWriter

    output = Path(output)
    info = clip_info_msg(motion, clip_id, ClipInfo.EVENT_START)
    frames = mocap_frame_msgs(motion, clip_id)
    metadata = {"source_file": motion.source, "terms": motion.terms, "clip_id": clip_id,
                "subject_mass_kg": motion.subject_mass_kg, "subject_height_m": motion.subject_height_m,
                "frame_rate_hz": motion.rate_hz, "frame_count": motion.frame_count}
    with BagWriter(output, storage=storage, metadata=metadata) as writer:
        writer.add_topic(CLIP_TOPIC, "retarget_msgs/msg/ClipInfo")
        writer.add_topic(FRAMES_TOPIC, "retarget_msgs/msg/MocapFrame")
        writer.write(CLIP_TOPIC, 0, serialize_message(info))
        for i, frame in enumerate(frames):
            writer.write(FRAMES_TOPIC, int(round(i / motion.rate_hz * 1e9)), serialize_message(frame))
    return output


def write_robot_motion_bag(motion, output: str | Path, topic: str = "/stable_motion", storage: str = "mcap") -> Path:
    """One retarget_msgs/RobotMotion message in a bag: the stable motion in the graph's own format."""
    from ..bagio import BagWriter
    from .messages import robot_motion_msg

    output = Path(output)
    if output.exists():
        import shutil

        shutil.rmtree(output)
    with BagWriter(output, storage=storage, metadata={"robot": motion.robot, "clip_id": motion.clip}) as writer:
        writer.add_topic(topic, "retarget_msgs/msg/RobotMotion")
        writer.write(topic, 0, serialize_message(robot_motion_msg(motion)))
    return output


def read_robot_motion_bag(path: str | Path):
    """The first retarget_msgs/RobotMotion of a bag (e.g. DIR/<clip>/stable_motion_bag) as a RobotMotion."""
    from rclpy.serialization import deserialize_message
    from retarget_msgs.msg import RobotMotion as RobotMotionMsg

    from ..bagio import read_bag
    from ..errors import InputError
    from .messages import robot_motion_from_msg

    for _topic, msgtype, _t, raw in read_bag(path):
        if msgtype == "retarget_msgs/msg/RobotMotion":
            return robot_motion_from_msg(deserialize_message(bytes(raw), RobotMotionMsg))
    raise InputError("no retarget_msgs/RobotMotion message in this bag", str(path))
