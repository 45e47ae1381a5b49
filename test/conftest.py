"""Shared fixtures: an isolated ROS domain per test, the real-data folder, synthetic clips."""

from __future__ import annotations

import fcntl
import itertools
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from retarget_ros.ros_env import clean_stale_shared_memory, ros_environment  # noqa: E402
from retarget_ros.config import real_data_dir  # noqa: E402  (tests import it from here)

# Each test run leases a block of 20 ROS domains (20-39, 40-59 or 80-99; the benches use 70-79)
# and gives each test its own: two test runs on one machine (a fresh-clone CI run next to a
# developer's) used to share 20-59 and see each other's nodes.
DOMAIN_BLOCKS = (20, 40, 80)
DOMAIN_BLOCK_SIZE = 20


def _lease_domain_block():
    """(first domain id, open lock file) of a block no other test run holds; the lock (flock)
    lasts as long as this process. With every block taken, waits for the first to be free."""
    lock_dir = Path(tempfile.gettempdir()) / "retarget_ros_test_domains"
    lock_dir.mkdir(exist_ok=True)
    for first in DOMAIN_BLOCKS:
        handle = open(lock_dir / f"{first}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return first, handle
        except BlockingIOError:
            handle.close()
    first = DOMAIN_BLOCKS[0]
    print(f"every ROS domain block is held by another test run: waiting for domains {first}-{first + DOMAIN_BLOCK_SIZE - 1}")
    handle = open(lock_dir / f"{first}.lock", "w")
    fcntl.flock(handle, fcntl.LOCK_EX)
    return first, handle


_DOMAINS = None
_DOMAIN_LEASE = None


@pytest.fixture
def domain_id() -> int:
    global _DOMAINS, _DOMAIN_LEASE
    if _DOMAINS is None:  # leased at the first test that needs ROS, not at collection
        first, _DOMAIN_LEASE = _lease_domain_block()
        # Shared-memory files of nodes killed in earlier runs (the fault tests kill some) are
        # suspected of slowing participant shutdown: start the run without them.
        cleaned = clean_stale_shared_memory()
        if cleaned:
            print(f"fastdds shm clean: {cleaned}")
        _DOMAINS = itertools.cycle(range(first, first + DOMAIN_BLOCK_SIZE))
    return next(_DOMAINS)


@pytest.fixture
def ros_env(domain_id) -> dict:
    env = ros_environment(domain_id)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    return env


@pytest.fixture(autouse=True)
def _no_thread_left_behind():
    """A test ends its threads: one left running (a node's worker not ended by destroy_node)
    turned the second core off for every later test in the process (second_core.available)."""
    import threading

    before = set(threading.enumerate())
    yield
    left = [t for t in threading.enumerate() if t not in before]
    for t in left:
        t.join(timeout=5.0)  # a thread that is ending: wait for it, not a fixed sleep
    still = [t.name for t in left if t.is_alive()]
    assert not still, f"threads left running by the test: {still}"


@pytest.fixture
def in_process_node(domain_id):
    """``in_process_node(NodeClass)``: a node made in this process, rclpy initialised on the
    test's domain (loopback only) without signal handlers, so a test can call its callbacks
    directly; destroyed and rclpy shut down after the test."""
    from retarget_ros.ros_env import apply_ros_environment

    apply_ros_environment(domain_id)
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    made = []

    def make(node_class):
        made.append(node_class())
        return made[-1]

    try:
        yield make
    finally:
        for node in made:
            node.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture(scope="session")
def data_dir() -> Path:
    d = real_data_dir()
    if d is None:
        msg = "real mocap data not found (set RETARGET_DATA_DIR or provide ../shared/data)"
        print(f"SKIP: {msg}")
        pytest.skip(msg)
    return d


@pytest.fixture(scope="session")
def bags_dir() -> Path:
    return REPO / "bags"


def synthetic_motion(frames: int = 120, rate_hz: float = 120.0):
    """A few named points moving on circles: enough to exercise transport, not anatomy."""
    from retarget_ros.motion import MocapMotion

    t = np.arange(frames) / rate_hz
    names = ["a", "b", "c"]
    pos = np.zeros((frames, 3, 3))
    for k in range(3):
        pos[:, k, 0] = np.cos(t + k)
        pos[:, k, 1] = np.sin(t + k)
        pos[:, k, 2] = 0.5 * k
    return MocapMotion(names, pos, rate_hz, kind="markers", source="synthetic", terms="test data",
                       subject_mass_kg=70.0, subject_height_m=1.75)


@pytest.fixture
def synthetic_bag(tmp_path) -> Path:
    from retarget_ros.ros.bag_export import write_motion_bag

    return write_motion_bag(synthetic_motion(), tmp_path / "synthetic_bag", clip_id="synthetic")


def short_bag_from(bag: Path, out: Path, seconds: float, clip_id: str) -> Path:
    """The first ``seconds`` of a bundled bag, as a new bag (fast graph tests on real motion)."""
    from retarget_ros.ros.bag_export import write_motion_bag
    from retarget_ros.ros.clip_source import load_clip
    from retarget_ros.ros.messages import MocapFrameBuffer

    info, frames = load_clip(bag)
    buf = MocapFrameBuffer()
    buf.reset(info)
    for f in frames[: int(round(seconds * info.frame_rate_hz))]:
        buf.add(f)
    return write_motion_bag(buf.motion(), out, clip_id=clip_id)


@pytest.fixture(scope="session")
def short_dance_bag(tmp_path_factory) -> Path:
    return short_bag_from(REPO / "bags" / "cmu_05_02_modern_dance", tmp_path_factory.mktemp("bags") / "dance3s", 3.0,
                          "dance3s")
