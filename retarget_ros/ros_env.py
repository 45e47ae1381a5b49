"""The project's ROS network settings, applied by every entry point before rclpy starts.

DDS traffic must never leave loopback: discovery range LOCALHOST and an explicit domain id are
set here, whatever the caller's environment says. ``RETARGET_ROS_DOMAIN_ID`` chooses the id
(default 42); tests pick their own to stay isolated.
"""

from __future__ import annotations

import os
from pathlib import Path

DEFAULT_DOMAIN_ID = 42
DOMAIN_ENV = "RETARGET_ROS_DOMAIN_ID"


def ros_environment(domain_id: int | None = None, base: dict | None = None) -> dict:
    """A copy of ``base`` (default os.environ) with the project's ROS network settings."""
    env = dict(os.environ if base is None else base)
    if domain_id is None:
        domain_id = int(env.get(DOMAIN_ENV, DEFAULT_DOMAIN_ID))
    if not 0 <= domain_id <= 101:
        raise ValueError(f"ROS domain id must be in 0..101 (got {domain_id})")
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env[DOMAIN_ENV] = str(domain_id)
    env["ROS_STATIC_PEERS"] = ""
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; conflicts with the discovery range
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    profile = Path(__file__).resolve().parent.parent / "config" / "fastdds_profile.xml"
    if profile.is_file():
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(profile)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def apply_ros_environment(domain_id: int | None = None) -> dict:
    """Set the settings in this process (call before rclpy.init) and return them."""
    env = ros_environment(domain_id)
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", DOMAIN_ENV, "ROS_STATIC_PEERS",
                "RMW_IMPLEMENTATION", "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        if key in env:
            os.environ[key] = env[key]
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    return env


def clean_stale_shared_memory() -> str:
    """Remove the Fast DDS shared-memory files of dead processes; returns the tool's summary.

    A node killed by a signal leaves its /dev/shm port and segment files behind, and they pile up
    over a day of test runs. ``fastdds shm clean`` removes only files no live process holds a lock
    on, so it is safe while other ROS processes run. Returns "" where the tool is not installed.
    """
    import shutil
    import subprocess
    import sys

    tool = Path(sys.executable).with_name("fastdds")
    tool = str(tool) if tool.is_file() else shutil.which("fastdds")
    if not tool:
        return ""
    done = subprocess.run([tool, "shm", "clean"], capture_output=True, text=True, timeout=30)
    return " ".join(line.strip() for line in done.stdout.splitlines() if "cleaned" in line)
