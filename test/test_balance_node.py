"""The balance-controller node's tick handling, in process: its callbacks fed directly."""

from __future__ import annotations

from dataclasses import replace

import pytest

from retarget_ros.dynamic_mapping import sway_motion


@pytest.fixture
def controller_node(in_process_node):
    from retarget_ros.nodes.balance_controller import BalanceControllerNode

    return in_process_node(BalanceControllerNode)


def test_a_state_from_before_the_bridge_reset_is_not_answered(controller_node):
    """The controller can get /stable_motion before the bridge has reset to it; the bridge's last
    state of the clip before also carries tick 0. Answered, it started the new clip from a wrong
    first tick (the demo's ZMP RMS 39 instead of 27 mm): only states stamped with the motion's
    clip_id are answered."""
    from retarget_ros.ros import robot_io
    from retarget_ros.ros.messages import robot_motion_msg
    from retarget_ros.sim import SimRobot

    node = controller_node
    robot = node.robot
    sent = []
    node.cmd_pub.publish = sent.append
    motion = replace(sway_motion(robot, duration_s=1.0), clip="clip_b")
    node._on_motion(robot_motion_msg(motion))
    state = SimRobot(robot, control_rate_hz=node.rate).reset(motion.q_full(0))

    def tick(clip_id: str, k: int) -> None:
        for key, msg in robot_io.encode_state(state, robot.joint_names, k, 1.0, k / node.rate, clip_id=clip_id).items():
            node._on_part(key, msg)

    tick("clip_a", 0)  # the previous clip's state, published before the reset
    assert sent == [] and node.start_tick is None
    tick("clip_b", 0)
    assert len(sent) == 1 and node.start_tick == 0
    assert len(sent[0].position) == len(robot.joint_names)
    tick("clip_b", 1)
    assert len(sent) == 2
