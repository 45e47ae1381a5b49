"""The user commands that run without a ROS graph: fit-human, map-kinematic, convert, perform --offline."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import yaml


def _cli(args, env, timeout=600):
    return subprocess.run([sys.executable, "-m", "retarget_ros.cli", *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_fit_human_writes_yaml_and_plot(data_dir, tmp_path, ros_env):
    out = tmp_path / "walker.yaml"
    res = _cli(["fit-human", str(data_dir / "forceplates" / "FunctionalWalk.c3d"), "-o", str(out)], ros_env)
    assert res.returncode == 0, res.stderr
    params = yaml.safe_load(out.read_text())["/**"]["ros__parameters"]["human_model"]
    assert params["mass_kg"] == 60.0
    assert (tmp_path / "walker_fit.png").stat().st_size > 10_000
    assert "rms" in res.stdout.lower()


def test_map_kinematic_and_convert_on_a_bag(short_dance_bag, tmp_path, ros_env):
    npz = tmp_path / "kin.npz"
    res = _cli(["map-kinematic", str(short_dance_bag), "--robot", "g1", "-o", str(npz)], ros_env)
    assert res.returncode == 0, res.stderr
    from retarget_ros.robot_motion import RobotMotion

    kin = RobotMotion.load_npz(npz)
    assert kin.frame_count == 300 and kin.robot == "g1"

    res = _cli(["convert", str(short_dance_bag), "--robot", "g1", "-o", str(tmp_path / "conv"), "-j", "1"], ros_env)
    assert res.returncode == 0, res.stderr
    clip_dir = tmp_path / "conv" / "dance3s"
    metrics = json.loads((clip_dir / "metrics.json").read_text())
    assert metrics["frames"] == 300 and metrics["robot"] == "g1"
    stable = RobotMotion.load_npz(clip_dir / "stable_motion.npz")
    assert stable.com is not None and np.isfinite(stable.com).all()
    header = (clip_dir / "stable_motion.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["time_s", "pelvis_x"] and header[-len(stable.joint_names):] == stable.joint_names
    for fig in ("fig5_zmp_footprints.png", "fig6_com_zmp.png", "fig7_pelvis.png"):
        assert (clip_dir / fig).is_file(), fig
    # the printed line says what metrics.json says: the plan, then the performance
    line = next(ln for ln in res.stdout.splitlines() if " -> " in ln)
    assert f"planned ZMP inside {100 * metrics['planned_zmp_in_support_fraction']:.1f} %" in line, line
    assert f"joint velocity limit exceeded {metrics['planned_joint_velocity_violations']} times" in line, line
    assert ("no fall" if not metrics["fell"] else "fell (") in line and "measured ZMP inside" in line, line

    res = _cli(["perform", str(clip_dir / "stable_motion.npz"), "--robot", "g1", "--offline"], ros_env)
    assert res.returncode in (0, 1) and "ZMP inside" in res.stdout, res.stderr
    # a preset's gains reach the performance, and its lower-body options the kinematic mapping
    res_g1 = _cli(["perform", str(clip_dir / "stable_motion.npz"), "--robot", "g1", "--offline", "--preset", "g1"], ros_env)
    assert res_g1.returncode in (0, 1) and "ZMP inside" in res_g1.stdout and res_g1.stdout != res.stdout, res_g1.stderr
    npz_g1 = tmp_path / "kin_g1.npz"
    assert _cli(["map-kinematic", str(short_dance_bag), "-o", str(npz_g1), "--preset", "g1"], ros_env).returncode == 0
    assert not np.allclose(RobotMotion.load_npz(npz_g1).q_joints, kin.q_joints)
