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


@pytest.fixture(autouse=True)
def _no_stray_threads():
    """beside() forks only from a one-thread process: a thread an earlier test left running (a
    node's worker not ended by destroy_node) would turn every fork here off."""
    import threading

    others = [t.name for t in threading.enumerate() if t is not threading.main_thread()]
    assert not others, f"threads left by an earlier test: {others}"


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


def test_an_error_in_the_callers_own_work_kills_the_child():
    read_fd, write_fd = os.pipe()
    try:
        with pytest.raises(ValueError, match="the caller's part"):
            with second_core.beside(_block_forever, read_fd) as job:
                pid = job._pid
                raise ValueError("the caller's part failed")
        with pytest.raises(ChildProcessError):  # killed and reaped, not left to the garbage collector
            os.waitpid(pid, os.WNOHANG)
    finally:
        os.close(read_fd)
        os.close(write_fd)


def _recording(monkeypatch, module) -> list:
    """The Beside objects ``module`` makes from here on, each as (the function's name, job)."""
    jobs = []

    def recording_beside(fn, *args, **kwargs):
        jobs.append((fn.__name__, second_core.beside(fn, *args, **kwargs)))
        return jobs[-1][1]

    monkeypatch.setattr(module, "beside", recording_beside)
    return jobs


def test_dynamic_mapping_is_the_same_with_the_second_pass_on_the_second_core(monkeypatch):
    # the ZMP far beyond the feet: unreached CoM frames (a relief round) and a plan below 99 %
    # inside (the second pass), so map_dynamic starts the second pass in a child where the passes
    # part and runs the first pass's end and the relief rounds meanwhile
    import retarget_ros.dynamic_mapping as dm

    g1 = RobotModel.load("g1")
    motion = sway_motion(g1, duration_s=4.0, rate_hz=100.0, amplitude=2.5)
    jobs = _recording(monkeypatch, dm)
    both = map_dynamic(motion, g1, DynamicOptions(desired_zmp_inside_margin_m=None))
    assert [(name, job.forked) for name, job in jobs] == [("second_pass", True)]
    serial = map_dynamic(motion, g1, DynamicOptions(desired_zmp_inside_margin_m=None, second_core=False))
    assert len(jobs) == 2 and not jobs[1][1].forked
    assert any(m.startswith("reach relief") for m in both.messages) and any("second pass" in m for m in both.messages)
    for name in ("q_joints", "pelvis_position", "com"):
        assert np.array_equal(getattr(both.motion, name), getattr(serial.motion, name)), name
    assert both.messages == serial.messages and both.iterations == serial.iterations
    assert both.zmp_in_support_fraction == serial.zmp_in_support_fraction


def test_a_second_pass_started_early_is_dropped_when_the_first_pass_is_inside(monkeypatch):
    import retarget_ros.dynamic_mapping as dm

    g1 = RobotModel.load("g1")
    motion = sway_motion(g1, duration_s=4.0, rate_hz=100.0, amplitude=0.02)
    jobs = _recording(monkeypatch, dm)
    res = map_dynamic(motion, g1, DynamicOptions())
    assert res.zmp_in_support_fraction >= DynamicOptions().second_pass_below
    assert [(name, job.forked) for name, job in jobs] == [("second_pass", True)]
    pid = jobs[0][1]._pid
    with pytest.raises(ChildProcessError):  # killed and reaped
        os.waitpid(pid, os.WNOHANG)
    assert not any("second pass" in m for m in res.messages)
    serial = map_dynamic(motion, g1, DynamicOptions(second_core=False))
    assert np.array_equal(res.motion.q_joints, serial.motion.q_joints)


def test_kinematic_mapping_is_the_same_with_the_upper_body_and_the_right_leg_on_the_second_core(monkeypatch):
    import retarget_ros.kinematic_mapping as km
    import retarget_ros.lower_body as lb

    robot = RobotModel.load("g1")
    lm, zmp, _ = walk(rate_hz=120.0, steps=2)
    jobs = _recording(monkeypatch, km)
    leg_jobs = _recording(monkeypatch, lb)
    runs = []
    for flag in (True, False):
        runs.append(map_kinematic(lm, robot, ZmpTrajectory(zmp, lm.rate_hz), KinematicOptions(second_core=flag)))
        assert [(name, job.forked) for name, job in jobs] == [("_map_upper", flag)]
        # the first leg pass (and any pelvis fix pass: "resolved") solves the right leg beside the left
        assert leg_jobs and leg_jobs[0][0] == "first_pass"
        assert all(job.forked == flag for _, job in leg_jobs)
        jobs.clear()
        leg_jobs.clear()
    assert np.array_equal(runs[0].motion.q_joints, runs[1].motion.q_joints)
    assert runs[0].report.hand_error_p95_mm == runs[1].report.hand_error_p95_mm
