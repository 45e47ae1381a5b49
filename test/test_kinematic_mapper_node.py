"""The kinematic-mapper node's mappings, in process: its callbacks fed directly."""

from __future__ import annotations

import pytest

from retarget_ros.errors import InputError


@pytest.fixture
def mapper_node(in_process_node):
    from retarget_ros.nodes.kinematic_mapper import KinematicMapper

    return in_process_node(KinematicMapper)


def test_a_preview_does_not_map_beside_the_clip(mapper_node, bags_dir, monkeypatch):
    """The robot model's chains cache their kinematics: a preview mapped while the clip was being
    mapped changed the clip's arm angles (up to 3e-5 rad; two replays of one bag differed). The
    node maps one at a time: a preview is skipped while the clip maps, and the clip maps holding
    the lock a preview takes."""
    import retarget_ros.nodes.kinematic_mapper as km
    from retarget_ros.ros.clip_source import load_mocap_motion
    from retarget_ros.ros.messages import clip_info_msg, mocap_frame_msgs
    from retarget_msgs.msg import ClipInfo

    from rclpy.parameter import Parameter

    node = mapper_node
    # The node's own preview thread would map the fed frames beside this test's direct calls.
    node.set_parameters([Parameter("preview_rate_hz", value=0.0)])
    calls = []  # (who, whether the mapping lock was held)

    def recording_map_kinematic(landmarks, robot, zmp, options):
        calls.append((zmp.method, node.mapping_lock.locked()))
        raise InputError("recorded, not mapped")

    monkeypatch.setattr(km, "map_kinematic", recording_map_kinematic)
    published = []
    node.preview_pub.publish = published.append
    motion = load_mocap_motion(bags_dir / "cmu_05_02_modern_dance_5s").slice(0, 120)
    node._on_clip(clip_info_msg(motion, "clip", ClipInfo.EVENT_START))
    frames = mocap_frame_msgs(motion, "clip")
    for msg in frames:
        node._on_frame(msg)
    assert len(node.buffer) == motion.frame_count

    with node.mapping_lock:  # the clip being mapped
        node._preview(frames[-1])
    assert calls == [] and published == []
    node._preview(frames[-1])
    assert calls == [("preview", True)] and not node.mapping_lock.locked()

    node._map_clip(node.buffer.info, node.buffer, {})
    assert calls[1:] == [(calls[1][0], True)] and calls[1][0] != "preview"
    assert not node.mapping_lock.locked()


def test_the_preview_thread_ends_with_the_node(in_process_node):  # the fixture: rclpy initialised
    import threading

    from retarget_ros.nodes.kinematic_mapper import KinematicMapper

    before = threading.active_count()
    node = KinematicMapper()  # made here, not by the fixture (which would destroy it again)
    assert node._preview_thread.is_alive() and threading.active_count() == before + 1
    node.destroy_node()
    assert not node._preview_thread.is_alive() and threading.active_count() == before
