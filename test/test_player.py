"""Mocap player node: rate, start offset, loop, pause/resume, /clock, end-of-clip event."""

from __future__ import annotations

import threading

from rosgraph_msgs.msg import Clock
from retarget_msgs.msg import ClipInfo, MocapFrame
from std_srvs.srv import Trigger

from retarget_ros.graph_spec import graph_nodes
from retarget_ros.orchestrator import Graph
from retarget_ros.ros.messages import to_seconds
from retarget_ros.ros.qos import LATCHED, STREAM
from ros_helpers import RosProbe


LAST_FRAME = 119  # the synthetic bag has 120 frames


def _run_player(bag, domain_id, params, laps, timeout_s=60, actions=None):
    """Run the player until it announced ``laps`` clip ENDs and their last frames arrived."""
    probe = RosProbe(domain_id)
    # each topic's own event: an END on /mocap/clip may be delivered before the lap's last frame
    frames, frames_done = probe.collect(MocapFrame, "/mocap/frames", STREAM,
                                        until=lambda ms: sum(m.frame_index == LAST_FRAME for m in ms) >= laps)
    clocks, _ = probe.collect(Clock, "/clock", 10)
    events, done = probe.collect(ClipInfo, "/mocap/clip", LATCHED,
                                 until=lambda ms: sum(m.event == ClipInfo.EVENT_END for m in ms) >= laps)
    graph = Graph(graph_nodes(["mocap_player"], source=str(bag), overrides={"mocap_player": {"autostart": False, **params}}),
                  domain_id=domain_id, echo_logs=False)
    try:
        graph.start()
        graph.wait_ready(timeout=60)
        assert probe.call(Trigger, "/mocap_player/start", Trigger.Request()).success
        if actions:
            actions(probe, frames)
        assert done.wait(timeout_s), f"events: {[(e.event, e.clip_id) for e in events]}"
        assert frames_done.wait(timeout_s), f"the last frame of each of {laps} laps never arrived: got {len(frames)} frames"
    finally:
        graph.stop()
        probe.close()
    return frames, clocks, events


def test_rate_offset_and_clock(synthetic_bag, domain_id):
    # 120 frames at 120 Hz, from 0.5 s on, at 4x.
    frames, clocks, events = _run_player(synthetic_bag, domain_id, {"rate": 4.0, "start_offset_s": 0.5}, laps=1)
    assert [f.frame_index for f in frames] == list(range(60, 120))
    stamps = [to_seconds(f.header.stamp) for f in frames]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert abs((stamps[-1] - stamps[0]) - 59 / 120) < 1e-6  # stamps keep the capture's spacing at any rate
    clock_s = [to_seconds(c.clock) for c in clocks]
    assert clock_s == sorted(clock_s) and clock_s[-1] >= stamps[-1]
    assert events[-1].event == ClipInfo.EVENT_END and events[-1].clip_id == "synthetic"


def test_loop_announces_each_lap_and_clock_never_goes_back(synthetic_bag, domain_id):
    frames, clocks, events = _run_player(synthetic_bag, domain_id, {"rate": 8.0, "loop": True}, laps=2)
    ends = [e.clip_id for e in events if e.event == ClipInfo.EVENT_END]
    assert ends[:2] == ["synthetic", "synthetic#1"]
    assert len(frames) >= 240
    clock_s = [to_seconds(c.clock) for c in clocks]
    assert all(b >= a for a, b in zip(clock_s, clock_s[1:]))


def test_pause_and_resume(synthetic_bag, domain_id):
    seen_while_paused = {}

    def pause_then_resume(probe, frames):
        arrived = threading.Event()
        while len(frames) < 10:
            arrived.wait(0.01)
        answer = probe.call(Trigger, "/mocap_player/pause", Trigger.Request())
        assert answer.success
        paused_at = int(answer.message.rsplit(" ", 1)[-1])  # "paused at frame N": N is the next to send
        # No frame from N on may arrive while paused: watch a window of 0.5 s (a measurement, not a sync).
        arrived.wait(0.5)
        seen_while_paused["n"] = sum(f.frame_index >= paused_at for f in frames)
        assert probe.call(Trigger, "/mocap_player/resume", Trigger.Request()).success

    frames, _, _ = _run_player(synthetic_bag, domain_id, {"rate": 1.0}, laps=1, actions=pause_then_resume)
    assert seen_while_paused["n"] == 0
    assert [f.frame_index for f in frames] == list(range(120))  # resumed where it stopped, none lost
