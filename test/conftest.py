"""Shared fixtures: an isolated ROS domain per test, the real-data folder, synthetic clips."""

from __future__ import annotations

import itertools
import os
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from retarget_ros.ros_env import ros_environment  # noqa: E402
from retarget_ros.config import real_data_dir  # noqa: E402  (tests import it from here)

# Domains 20..59 for the suite (helpers' scratch runs use others); one per test, never reused in a run.
_DOMAINS = itertools.cycle(range(20, 60))


@pytest.fixture
def domain_id() -> int:
    return next(_DOMAINS)


@pytest.fixture
def ros_env(domain_id) -> dict:
    env = ros_environment(domain_id)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    return env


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
