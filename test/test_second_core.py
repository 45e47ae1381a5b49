"""second_core.beside: work in a forked child with the caller's result, errors and fallbacks; and
the mappings that use it give the same result with and without the second core."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from synthetic_human import walk

from retarget_ros import second_core
from retarget_ros.dynamic_mapping import DynamicOptions, map_dynamic, sway_motion
from retarget_ros.kinematic_mapping import KinematicOptions, map_kinematic
from retarget_ros.robot_model import RobotModel
from retarget_ros.zmp_trajectory import ZmpTrajectory

pytestmark = pytest.mark.skipif(not second_core.available(), reason="no second core or no fork here")

PARENT = os.getpid()


def _pid_and_square(x):
    return os.getpid(), x * x


def _fail(text):
    raise ValueError(text)


def _die_in_the_child():
    if os.getpid() != PARENT:
        os.kill(os.getpid(), signal.SIGKILL)
    return "computed in the parent"


def _block_forever(read_fd):
    os.read(read_fd, 1)  # nothing is ever written: only a kill ends it


def test_the_work_runs_in_a_child_and_its_result_comes_back():
    job = second_core.beside(_pid_and_square, np.arange(4.0))
    assert job.forked
    pid, value = job.result()
    assert pid != PARENT and np.array_equal(value, np.arange(4.0) ** 2)
    assert job.result()[0] == pid  # asked again: the same answer, no second run


def test_an_error_in_the_child_is_raised_in_the_caller():
    job = second_core.beside(_fail, "bad frames 3-5")
    with pytest.raises(ValueError, match="bad frames 3-5"):
        job.result()


def test_a_child_that_dies_is_not_lost_work(capfd):
    job = second_core.beside(_die_in_the_child)
    assert job.forked
    assert job.result() == "computed in the parent"
    assert "ended without a result (signal 9" in capfd.readouterr().err


def test_switched_off_the_work_runs_in_the_caller(monkeypatch):
    job = second_core.beside(_pid_and_square, 3, enabled=False)
    assert not job.forked and job.result() == (PARENT, 9)
    monkeypatch.setenv(second_core.ENV_SWITCH, "0")
    assert not second_core.available()
    job = second_core.beside(_pid_and_square, 2)
    assert not job.forked and job.result() == (PARENT, 4)


def test_a_cancelled_child_is_killed_and_reaped():
    read_fd, write_fd = os.pipe()
    try:
        job = second_core.beside(_block_forever, read_fd)
        pid = job._pid
        job.cancel()
        with pytest.raises(ChildProcessError):  # reaped: no zombie left to wait for
            os.waitpid(pid, os.WNOHANG)
    finally:
        os.close(read_fd)
        os.close(write_fd)


def _recording(monkeypatch, module) -> list:
    """The Beside objects ``module`` makes from here on."""
    jobs = []

    def recording_beside(*args, **kwargs):
        jobs.append(second_core.beside(*args, **kwargs))
        return jobs[-1]

    monkeypatch.setattr(module, "beside", recording_beside)
    return jobs


def test_dynamic_mapping_is_the_same_with_the_relief_rounds_on_the_second_core(monkeypatch):
    # the ZMP far beyond the feet: unreached CoM frames (a relief round) and a plan below 99 %
    # inside (the second pass), so map_dynamic runs the rounds beside the second pass
    import retarget_ros.dynamic_mapping as dm

    g1 = RobotModel.load("g1")
    motion = sway_motion(g1, duration_s=4.0, rate_hz=100.0, amplitude=2.5)
    jobs = _recording(monkeypatch, dm)
    both = map_dynamic(motion, g1, DynamicOptions(desired_zmp_inside_margin_m=None))
    assert len(jobs) == 1 and jobs[0].forked
    serial = map_dynamic(motion, g1, DynamicOptions(desired_zmp_inside_margin_m=None, second_core=False))
    assert len(jobs) == 2 and not jobs[1].forked
    assert any(m.startswith("reach relief") for m in both.messages) and any("second pass" in m for m in both.messages)
    for name in ("q_joints", "pelvis_position", "com"):
        assert np.array_equal(getattr(both.motion, name), getattr(serial.motion, name)), name
    assert both.messages == serial.messages and both.iterations == serial.iterations
    assert both.zmp_in_support_fraction == serial.zmp_in_support_fraction


def test_kinematic_mapping_is_the_same_with_the_upper_body_on_the_second_core(monkeypatch):
    import retarget_ros.kinematic_mapping as km

    robot = RobotModel.load("g1")
    lm, zmp, _ = walk(rate_hz=120.0, steps=2)
    jobs = _recording(monkeypatch, km)
    runs = [map_kinematic(lm, robot, ZmpTrajectory(zmp, lm.rate_hz), KinematicOptions(second_core=flag))
            for flag in (True, False)]
    assert [job.forked for job in jobs] == [True, False]
    assert np.array_equal(runs[0].motion.q_joints, runs[1].motion.q_joints)
    assert runs[0].report.hand_error_p95_mm == runs[1].report.hand_error_p95_mm
