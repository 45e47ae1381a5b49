"""Load a clip for replay: from an mcap/sqlite3 bag written by ``retarget-ros import``, or a
mocap file imported on the fly. Returns the ClipInfo and every MocapFrame as messages."""

from __future__ import annotations

from pathlib import Path

from rclpy.serialization import deserialize_message
from retarget_msgs.msg import ClipInfo, MocapFrame

from ..errors import InputError
from .messages import clip_info_msg, mocap_frame_msgs

FRAMES_TOPIC = "/mocap/frames"
CLIP_TOPIC = "/mocap/clip"
MOCAP_SUFFIXES = (".c3d", ".bvh", ".amc")


def is_mocap_file(path: str | Path) -> bool:
    return Path(path).suffix.lower() in MOCAP_SUFFIXES


def load_clip(path: str | Path, clip_id: str = "") -> tuple[ClipInfo, list[MocapFrame]]:
    path = Path(path)
    if is_mocap_file(path):
        from ..importers import load_motion

        motion = load_motion(path)
        clip_id = clip_id or path.stem
        return clip_info_msg(motion, clip_id, ClipInfo.EVENT_START), mocap_frame_msgs(motion, clip_id)
    return _load_bag(path, clip_id)


def _load_bag(path: Path, clip_id: str) -> tuple[ClipInfo, list[MocapFrame]]:
    from ..bagio import read_bag

    info = None
    frames: list[MocapFrame] = []
    for topic, _type, _stamp, raw in read_bag(path, topics=[FRAMES_TOPIC, CLIP_TOPIC]):
        if topic == CLIP_TOPIC and info is None:
            info = deserialize_message(bytes(raw), ClipInfo)
        elif topic == FRAMES_TOPIC:
            frames.append(deserialize_message(bytes(raw), MocapFrame))
    if not frames:
        raise InputError(f"no {FRAMES_TOPIC} messages (is this a bag made by 'retarget-ros import'?)", str(path))
    if info is None:
        raise InputError(f"no {CLIP_TOPIC} message with the clip's metadata", str(path))
    if clip_id:
        info.clip_id = clip_id
        for f in frames:
            f.clip_id = clip_id
    if len(frames) != info.frame_count:
        raise InputError(f"bag has {len(frames)} frames but its clip info says {info.frame_count} (truncated?)", str(path))
    return info, frames


def load_mocap_motion(path: str | Path):
    """A MocapMotion from a mocap file or from a bag made by ``retarget-ros import``."""
    if is_mocap_file(path):
        from ..importers import load_motion

        return load_motion(path)
    from .messages import MocapFrameBuffer

    info, frames = load_clip(path)
    buf = MocapFrameBuffer()
    buf.reset(info)
    for f in frames:
        buf.add(f)
    return buf.motion()
