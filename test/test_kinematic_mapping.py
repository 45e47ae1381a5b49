"""Kinematic mapping: support phases, Eq. 6, blends, Nakaoka baseline, synthetic and real clips."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from conftest import real_data_dir
from synthetic_human import walk

from retarget_ros.errors import InputError
from retarget_ros.footprint import DOUBLE, FEET, LEFT, RIGHT, Footprint
from retarget_ros.kinematic_mapping import KinematicOptions, map_kinematic
from retarget_ros.robot_model import RobotModel
from retarget_ros.support_phases import (
    SupportOptions,
    detect_support,
    hysteresis_contact,
    runs,
)
from retarget_ros.zmp_mapping import (
    blend_phase_changes,
    eq6_projection,
    nakaoka_zmp,
    project_zmp,
)
from retarget_ros.zmp_trajectory import ZmpTrajectory

RATE = 100.0


# ------------------------------------------------------------------ support phases

def test_hysteresis_does_not_chatter():
    o = SupportOptions()
    T = 200
    h = np.full(T, 0.10)
    h[50:150] = 0.04 + 0.008 * np.sin(np.arange(100))  # hovers between h_on (0.03) and h_off (0.05)
    h[60:140] = 0.01 + 0.025 * (np.arange(80) % 2)  # noisy near the floor, sometimes above h_on
    v = np.zeros(T)
    c = hysteresis_contact(h, v, o)
    assert not c[:60].any()  # never got below h_on before 60
    assert c[60:140].all()  # once down, stays down while below h_off
    assert not c[150:].any()
    # speed releases too, and blocks touch-down
    v2 = np.zeros(T)
    v2[100:110] = 1.0
    c2 = hysteresis_contact(np.zeros(T), v2, o)
    assert c2[:100].all() and not c2[100:110].any() and c2[110:].all()


def _feet(T, left_h, right_h, rate=RATE):
    sole = {"left": np.zeros((T, 3)), "right": np.zeros((T, 3))}
    sole["left"][:, 1], sole["right"][:, 1] = 0.1, -0.1
    sole["left"][:, 2], sole["right"][:, 2] = left_h, right_h
    R = {f: np.tile(np.eye(3), (T, 1, 1)) for f in sole}
    return sole, R


def test_support_phases_footprints_and_codes():
    T = 300
    lh = np.zeros(T)
    rh = np.zeros(T)
    lh[100:150] = 0.08 * np.sin(np.linspace(0, np.pi, 50))  # left swing
    rh[200:250] = 0.08 * np.sin(np.linspace(0, np.pi, 50))  # right swing
    sole, R = _feet(T, lh, rh)
    sole["left"][150:, 0] = 0.3  # stepped forward
    sup = detect_support(sole, R, RATE, SupportOptions(floor_z=0.0))
    assert sup.support[50] == DOUBLE and sup.support[125] == RIGHT and sup.support[225] == LEFT
    lf = [f for f in sup.footprints if f.foot == "left"]
    assert len(lf) == 2 and np.isclose(lf[1].position[0], 0.3) and abs(lf[1].yaw) < 1e-9


def test_short_shuffle_is_merged_into_the_stance_by_default():
    # a 0.12 s lift (the modern dance's shuffles) is no step for the robot: merged by default
    # (min_swing_s 0.16 s); the old 0.05 s threshold keeps it as a swing
    T = 300
    n = int(round(0.12 * RATE))
    lh = np.zeros(T)
    lh[100:100 + n] = 0.08 * np.sin(np.linspace(0, np.pi, n + 2)[1:-1])
    sole, R = _feet(T, lh, np.zeros(T))
    mid = 100 + n // 2
    merged = detect_support(sole, R, RATE, SupportOptions(floor_z=0.0))
    assert merged.support[mid] == DOUBLE
    assert len([f for f in merged.footprints if f.foot == "left"]) == 1
    kept = detect_support(sole, R, RATE, SupportOptions(floor_z=0.0, min_swing_s=0.05))
    assert kept.support[mid] == RIGHT
    assert len([f for f in kept.footprints if f.foot == "left"]) == 2


JITTER_PROOF = SupportOptions(floor_z=0.0, motion_cutoff_hz=5.0)


def _jittery_left_foot(rate: float, seconds: float, swing: tuple[float, float] | None, seed: int = 0):
    """Feet of a 120 Hz capture subsampled to ``rate``: the left sole jitters like the CMU modern
    dance's left toe (a 30 Hz, 2 cm wobble plus noise) and swings (8 cm up, 30 cm forward) over
    ``swing`` (s); the right foot is still."""
    t = np.arange(int(round(seconds * 120.0))) / 120.0
    rng = np.random.default_rng(seed)
    jitter = np.clip(rng.normal(0.0, 0.008, (len(t), 3)), -0.02, 0.02) * [1.0, 1.0, 0.3]
    jitter[:, 0] += 0.02 * np.sin(2 * np.pi * 30.0 * t + 0.3)
    lh = 0.008 + jitter[:, 2]
    lx = jitter[:, 0]
    if swing is not None:
        u = np.clip((t - swing[0]) / (swing[1] - swing[0]), 0.0, 1.0)
        lh = lh + 0.08 * np.sin(np.pi * u)
        lx = lx + 0.3 * u * u * (3 - 2 * u)
    sole, R = _feet(len(t), lh, np.full(len(t), 0.008))
    sole["left"][:, 0], sole["left"][:, 1] = lx, 0.1 + jitter[:, 1]
    step = int(round(120.0 / rate))
    return {f: p[::step] for f, p in sole.items()}, {f: r[::step] for f, r in R.items()}


def test_jitter_on_a_foot_at_rest_does_not_release_it():
    # +-2 cm at 30 Hz reads 2-3 m/s as raw speed (the rectified norm, averaged); the cap by the
    # low-passed position's speed keeps the foot down (the old speed alone: several false swings)
    sole, R = _jittery_left_foot(120.0, 3.0, swing=None)
    sup = detect_support(sole, R, 120.0, JITTER_PROOF)
    assert sup.contact["left"].all()
    assert len([f for f in sup.footprints if f.foot == "left"]) == 1


def test_jittery_foot_gives_the_same_stances_at_120_and_30_hz():
    stances = {}
    for rate in (120.0, 30.0):
        sole, R = _jittery_left_foot(rate, 3.0, swing=(1.2, 1.7))
        sup = detect_support(sole, R, rate, JITTER_PROOF)
        stances[rate] = np.array([(a / rate, (b + 1) / rate) for a, b in runs(sup.contact["left"])])
    # the raw speed alone (motion_cutoff_hz None): no left stance at 120 Hz, these two at 30 Hz
    assert len(stances[120.0]) == len(stances[30.0]) == 2
    lift_off, touch_down = stances[120.0][0, 1] - stances[30.0][0, 1], stances[120.0][1, 0] - stances[30.0][1, 0]
    assert abs(touch_down) <= 2 / 30.0 + 1e-9  # within two frames at 30 Hz
    # the jitter-raised raw speed may release up to motion_window_s before the low-passed one (the
    # window keeps the old lift-off timing the downstream stages were tuned on; 0 s: within a frame)
    assert -JITTER_PROOF.motion_window_s - 1 / 30.0 - 1e-9 <= lift_off <= 1 / 30.0 + 1e-9


def test_unreachable_swing_sole_gives_up_orientation_before_height():
    # a swing foot yawed and rolled beyond the leg's range: the plain IK (rotation weight 0.3 m/rad)
    # leaves the sole ~6 mm below its target (into the floor); with swing_rot_weight (the mapping's
    # default via LowerBodyOptions) the orientation is given up first and the sole stays at height
    import pinocchio as pin

    from retarget_ros.lower_body import LowerBodyOptions, leg_ik_trajectory
    from retarget_ros.robot_model import rot_z

    g1 = RobotModel.load("g1")
    ch = g1.leg_chain("left")
    ch.fk(g1.q_joints_initial()[ch.idx])
    p0, _ = ch.pose("sole")
    pel, Rp = np.zeros((1, 3)), np.eye(3)[None]
    fR = (rot_z(1.0) @ pin.exp3(np.array([-1.0, 0.0, 0.0])))[None]
    swing = np.zeros(1, bool)
    w = LowerBodyOptions().swing_rot_weight
    assert w is not None and w < 0.3
    sink = {}
    for key, weight in (("plain", None), ("swing", w)):
        q, ep, er, ok = leg_ik_trajectory(g1, pel, Rp, p0[None], fR, "left", restart_mask=swing, swing_rot_weight=weight)
        ch.fk(q[0])
        sink[key] = p0[2] - ch.position("sole")[2]
        assert not ok[0]
    assert sink["plain"] > 0.005
    assert sink["swing"] < 0.002
    # stance frames (restart_mask True) keep the plain weighting
    q_st, *_ = leg_ik_trajectory(g1, pel, Rp, p0[None], fR, "left", restart_mask=~swing, swing_rot_weight=w)
    q_pl, *_ = leg_ik_trajectory(g1, pel, Rp, p0[None], fR, "left", restart_mask=~swing)
    assert np.allclose(q_st, q_pl)


def test_sinking_swing_frames_are_re_solved_together_and_kept_only_if_higher():
    # swing soles turned and rolled beyond the leg's range, each solved from the initial pose: the
    # plain IK leaves them below their targets; re-solved together with swing_rot_weight, a frame
    # keeps the new pose only where its sole then sinks less, as the frame-by-frame solver would
    import pinocchio as pin

    from retarget_ros.lower_body import (
        ROT_WEIGHT,
        SMALL_BATCH,
        SWING_LOW_TOL,
        LowerBodyOptions,
        _chain_pose_ik,
        _resolve_sinking_swing,
    )
    from retarget_ros.robot_model import rot_z

    g1 = RobotModel.load("g1")
    ch = g1.leg_chain("left")
    home = g1.q_joints_initial()[ch.idx]
    ch.fk(home)
    p0, _ = ch.pose("sole")
    T = 2 * SMALL_BATCH
    p_t = np.tile(p0, (T, 1))
    R_t = np.stack([rot_z(a) @ pin.exp3(np.array([-1.0, 0.0, 0.0])) for a in np.linspace(0.8, 1.2, T)])
    lo, hi = ch.q_lower, ch.q_upper

    def sink_of(q):
        return p0[2] - np.array([(ch.fk(qt), ch.position("sole")[2])[1] for qt in q])

    plain = [_chain_pose_ik(ch, "sole", p_t[t], R_t[t], home, lo, hi, 1e-4, 1e-3, 30, 1e-8, ROT_WEIGHT) for t in range(T)]
    out = np.array([p[0] for p in plain])
    ep, er = np.array([p[1] for p in plain]), np.array([p[2] for p in plain])
    sink = sink_of(out)
    sinking = {t: sink[t] for t in range(T) if sink[t] > SWING_LOW_TOL}
    assert len(sinking) >= SMALL_BATCH  # solved as a batch
    before = out.copy()
    w = LowerBodyOptions().swing_rot_weight
    _resolve_sinking_swing(ch, out, ep, er, (p_t, R_t), np.tile(np.eye(3), (T, 1, 1)), sinking, 1e-4, 1e-3, 30, w)
    changed = np.abs(out - before).max(axis=1) > 0
    assert changed.any() and all(t in sinking for t in np.flatnonzero(changed))
    assert np.all(sink_of(out)[changed] < sink[changed] - 1e-3)
    for t in np.flatnonzero(changed):
        q1, ep1, _, _ = _chain_pose_ik(ch, "sole", p_t[t], R_t[t], before[t], lo, hi, 1e-4, 1e-3, 30, 1e-8, w)
        assert np.abs(q1 - out[t]).max() < 1e-6 and abs(ep1 - ep[t]) < 1e-9


@pytest.mark.parametrize("frames", [5, 40])
def test_pose_ik_of_a_few_frames_as_of_many(frames):
    # below SMALL_BATCH frames the IK runs frame by frame, above in one batch: the same results
    from retarget_ros.chain_batch import batch_chain
    from retarget_ros.lower_body import ROT_WEIGHT, SMALL_BATCH, _pose_ik_frames

    robot = RobotModel.load("g1")
    ch, q_true = _leg_samples(robot, "right", 2 * SMALL_BATCH + frames, 0.3, seed=5)
    p_t, R_t = batch_chain(ch).pose(q_true, "sole")
    p_t[::3, 2] -= 0.3  # every third out of reach
    seeds = np.tile(robot.q_joints_initial()[ch.idx], (len(p_t), 1))
    q_all, ep_all, er_all = _pose_ik_frames(ch, p_t, R_t, seeds, 1e-4, 1e-3, 30, ROT_WEIGHT)
    q, ep, er = _pose_ik_frames(ch, p_t[:frames], R_t[:frames], seeds[:frames], 1e-4, 1e-3, 30, ROT_WEIGHT)
    assert np.abs(q - q_all[:frames]).max() < 1e-6
    assert np.abs(ep - ep_all[:frames]).max() < 1e-9 and np.abs(er - er_all[:frames]).max() < 1e-8


# ------------------------------------------------------------------ batched chain kinematics and IK

def _leg_samples(robot, foot, T, spread, seed=0):
    """T random leg configurations around the initial pose (``spread`` rad), inside the limits."""
    ch = robot.leg_chain(foot)
    rng = np.random.default_rng(seed)
    q = robot.q_joints_initial()[ch.idx] + rng.normal(0.0, spread, (T, ch.n))
    return ch, np.clip(q, ch.q_lower + 0.02, ch.q_upper - 0.02)


@pytest.mark.parametrize("name", ["g1", "talos"])
def test_batch_chain_matches_kinematic_chain(name):
    from retarget_ros.chain_batch import batch_chain

    robot = RobotModel.load(name)
    rng = np.random.default_rng(1)
    chains = [robot.leg_chain(f) for f in ("left", "right")] + [robot.arm_chain(s) for s in robot.arm_joint_names]
    for ch in chains:
        bc = batch_chain(ch)
        q = rng.uniform(ch.q_lower, ch.q_upper, (40, ch.n))
        for key in ch.frame_ids:
            p, R = bc.pose(q, key)
            J = bc.jacobian(q, key)
            for t in range(len(q)):
                ch.fk(q[t])
                p1, R1 = ch.pose(key)
                assert np.abs(p[t] - p1).max() < 1e-10 and np.abs(R[t] - R1).max() < 1e-10
                assert np.abs(J[t] - ch.jacobian(key)).max() < 1e-10


def test_batched_log3_exp3_cross_and_box_ls_match_the_single_versions():
    import pinocchio as pin

    from retarget_ros.chain_batch import box_ls, cross, exp3, log3
    from retarget_ros.upper_body_ik import _box_ls

    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(30, 6, 3)), rng.normal(size=(6, 3))
    assert np.array_equal(cross(a, b), np.cross(a, b)) and np.array_equal(cross(b, a), np.cross(b, a))
    axes = rng.normal(size=(60, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([np.full(10, 1e-9), np.full(10, 1e-5), rng.uniform(0, 3, 30), np.pi - np.logspace(-9, -2, 10)])
    w = axes * angles[:, None]
    R = exp3(w)
    for i in range(len(w)):
        assert np.abs(R[i] - pin.exp3(w[i])).max() < 1e-12
        assert np.abs(log3(R[i:i + 1])[0] - pin.log3(R[i])).max() < 1e-6  # ~pi: the axis sign is a convention
    assert np.abs(log3(R[:50]) - w[:50]).max() < 1e-9
    A = rng.normal(size=(50, 20, 12))
    H = np.swapaxes(A, 1, 2) @ A + 1e-3 * np.eye(12)
    g = 3 * rng.normal(size=(50, 12))
    lo, hi = -rng.random((50, 12)), rng.random((50, 12))
    x = box_ls(H, g, lo, hi)
    assert all(np.abs(x[t] - _box_ls(H[t], g[t], lo[t], hi[t])).max() < 1e-10 for t in range(50))


@pytest.mark.parametrize("name", ["g1", "talos"])
def test_batched_ik_reaches_reachable_targets_as_the_sequential_solver(name):
    from retarget_ros.chain_batch import batch_chain, solve_pose
    from retarget_ros.lower_body import ROT_WEIGHT, _chain_pose_ik

    robot = RobotModel.load(name)
    for foot in ("left", "right"):
        ch, q_true = _leg_samples(robot, foot, 200, 0.3)
        bc = batch_chain(ch)
        p_t, R_t = bc.pose(q_true, "sole")
        home = robot.q_joints_initial()[ch.idx]
        q, ep, er, its = solve_pose(bc, "sole", p_t, R_t, np.tile(home, (len(q_true), 1)), ch.q_lower, ch.q_upper,
                                    1e-4, 1e-3, 30, 1e-8, ROT_WEIGHT)
        assert ep.max() < 1e-4 and er.max() < 1e-3
        assert np.all((q >= ch.q_lower) & (q <= ch.q_upper))
        p, _ = bc.pose(q, "sole")  # the reported errors are the real ones
        assert np.allclose(np.linalg.norm(p - p_t, axis=1), ep, atol=1e-12)
        for t in range(0, len(q_true), 10):  # frame by frame the same iteration as the sequential solver
            q1, _, _, it1 = _chain_pose_ik(ch, "sole", p_t[t], R_t[t], home, ch.q_lower, ch.q_upper, 1e-4, 1e-3, 30, 1e-8)
            assert np.abs(q1 - q[t]).max() < 1e-6 and it1 == its[t]


@pytest.mark.parametrize("name", ["g1", "talos"])
def test_batched_ik_unreachable_targets_end_as_the_sequential_solver(name):
    from retarget_ros.chain_batch import batch_chain, solve_pose
    from retarget_ros.lower_body import ROT_WEIGHT, _chain_pose_ik

    robot = RobotModel.load(name)
    ch, q_true = _leg_samples(robot, "left", 60, 0.3, seed=3)
    bc = batch_chain(ch)
    p_t, R_t = bc.pose(q_true, "sole")
    p_t = p_t - np.array([0.0, 0.0, 0.4])  # 40 cm lower: out of reach
    rw = np.where(np.arange(len(p_t)) % 2, ROT_WEIGHT, 0.05)  # a rotation weight per frame
    seeds = q_true.copy()
    q, ep, er, _ = solve_pose(bc, "sole", p_t, R_t, seeds, ch.q_lower, ch.q_upper, 1e-4, 1e-3, 30, 1e-8, rw)
    assert ep.min() > 0.05
    assert np.all((q >= ch.q_lower) & (q <= ch.q_upper))
    for t in range(len(p_t)):
        _, ep1, er1, _ = _chain_pose_ik(ch, "sole", p_t[t], R_t[t], seeds[t], ch.q_lower, ch.q_upper, 1e-4, 1e-3, 30,
                                        1e-8, rw[t])
        assert ep[t] + rw[t] * er[t] <= ep1 + rw[t] * er1 + 1e-6


def test_batched_ik_hands_its_last_frames_to_the_per_frame_kernel_unchanged(monkeypatch):
    # reachable targets and a few out of reach (they iterate longest), a rotation weight per frame:
    # the batch that finishes its last HANDOFF_FRAMES frames one by one (solve_pose_one, state
    # carried over) ends where the batch that runs every iteration itself does, iteration counts
    # included
    import retarget_ros.chain_batch as cb
    from retarget_ros.lower_body import ROT_WEIGHT

    robot = RobotModel.load("g1")
    ch, q_true = _leg_samples(robot, "left", 40, 0.3, seed=5)
    bc = cb.batch_chain(ch)
    p_t, R_t = bc.pose(q_true, "sole")
    p_t[::8] -= np.array([0.0, 0.0, 0.3])
    rw = np.where(np.arange(len(p_t)) % 2, ROT_WEIGHT, 0.05)
    home = np.tile(robot.q_joints_initial()[ch.idx], (len(p_t), 1))
    args = (bc, "sole", p_t, R_t, home, ch.q_lower, ch.q_upper, 1e-4, 1e-3, 30, 1e-8, rw)
    assert cb.HANDOFF_FRAMES > 0
    one, calls = cb.solve_pose_one, []
    monkeypatch.setattr(cb, "solve_pose_one", lambda *a: calls.append(a) or one(*a))
    handed = cb.solve_pose(*args)
    assert 0 < len(calls) <= cb.HANDOFF_FRAMES
    monkeypatch.setattr(cb, "HANDOFF_FRAMES", -1)
    batched = cb.solve_pose(*args)
    for a, b in zip(handed[:3], batched[:3]):
        assert np.abs(a - b).max() < 1e-9
    assert np.array_equal(handed[3], batched[3]) and handed[3].max() > 5  # some frames did iterate on


@pytest.mark.parametrize("name", ["g1", "talos"])
def test_batched_leg_ik_trajectory_as_the_sequential_one(name):
    # a squat too deep for the legs in its middle (off target there: the sequential path's frames),
    # a swing phase with a turned foot: the batched trajectory is never worse frame by frame,
    # inside the limits and no less continuous
    from retarget_ros.lower_body import LowerBodyOptions, leg_ik_trajectory
    from retarget_ros.robot_model import rot_z

    robot = RobotModel.load(name)
    T = 240
    s = np.linspace(0.0, 1.0, T)
    q0 = robot.q_initial()
    foot = {f: robot.sole_pose(q0, f) for f in ("left", "right")}
    pel = np.tile(q0[:3], (T, 1))
    pel[:, 2] += 0.12 * np.sin(np.pi * s) - 0.05 * np.sin(3 * np.pi * s) ** 2  # up (out of reach), then down
    pel[:, 0] += 0.1 * np.sin(2 * np.pi * s)
    Rp = np.stack([rot_z(0.3 * np.sin(2 * np.pi * t)) for t in s])
    stance = np.ones(T, bool)
    stance[140:200] = False
    cost = {}
    for f in ("left", "right"):
        fp = np.tile(foot[f][0], (T, 1))
        fR = np.tile(foot[f][1], (T, 1, 1))
        fp[~stance, 2] += 0.1 * np.sin(np.linspace(0, np.pi, (~stance).sum()))
        fR[~stance] = rot_z(0.9) @ fR[~stance]
        kw = {"restart_mask": stance, "swing_rot_weight": LowerBodyOptions().swing_rot_weight}
        out = {b: leg_ik_trajectory(robot, pel, Rp, fp, fR, f, batched=b, **kw) for b in (False, True)}
        ch = robot.leg_chain(f)
        for b, (q, ep, er, ok) in out.items():
            assert np.all((q >= ch.q_lower - 1e-12) & (q <= ch.q_upper + 1e-12))
            cost[f, b] = ep + 0.3 * er
        assert (~out[False][3]).sum() > 10  # the case has off-target frames
        assert np.all(cost[f, True] <= cost[f, False] + 1e-3)
        assert out[True][3].sum() >= out[False][3].sum()
        jump = {b: np.abs(np.diff(out[b][0], axis=0)).max() for b in out}
        assert jump[True] <= jump[False] + 0.02


def test_flight_raises_with_frames_and_short_flight_is_bridged():
    T = 300
    h = np.zeros(T)
    h[100:160] = 0.2
    sole, R = _feet(T, h, h)
    with pytest.raises(InputError, match=r"flight.*frames 1\d\d-1\d\d"):
        detect_support(sole, R, RATE, SupportOptions(floor_z=0.0), source="clip.bvh")
    h2 = np.zeros(T)
    h2[100:103] = 0.2  # 0.03 s: bridged
    sole, R = _feet(T, h2, h2)
    sup = detect_support(sole, R, RATE, SupportOptions(floor_z=0.0, min_swing_s=0.0))
    assert np.all(sup.support != 0) and sup.bridged_frames >= 1


# ------------------------------------------------------------------ ZMP mapping

def test_eq6_projection_and_scaling():
    a_h, b_h = np.array([[0.0, 0.1]]), np.array([[0.4, -0.1]])
    a_r, b_r = np.array([[1.0, 0.1]]), np.array([[1.2, -0.1]])  # robot: shorter step
    s = b_h - a_h
    n = np.array([[-s[0, 1], s[0, 0]]]) / np.linalg.norm(s)
    for lam in (0.0, 0.25, 0.5, 1.0):
        p = a_h + lam * s + 0.05 * n  # off the line: projected
        out = eq6_projection(p, a_h, b_h, a_r, b_r)
        assert np.allclose(out, a_r + lam * (b_r - a_r))
    # outside the segment: clamped to the foot centre
    assert np.allclose(eq6_projection(a_h - 0.5 * s, a_h, b_h, a_r, b_r), a_r)
    assert np.allclose(eq6_projection(a_h + 2 * s, a_h, b_h, a_r, b_r, clamp=False), a_r + 2 * (b_r - a_r))


def _two_step_case(rate=RATE):
    T = 300
    support = np.full(T, DOUBLE, np.int8)
    support[60:140] = RIGHT  # left swing
    support[160:240] = LEFT
    fps_h = [Footprint("left", 0, 59, [0, 0.1, 0], 0), Footprint("right", 0, 159, [0, -0.1, 0], 0),
             Footprint("left", 140, 299, [0.5, 0.1, 0], 0), Footprint("right", 240, 299, [1.0, -0.1, 0], 0)]
    fps_r = [Footprint(f.foot, f.start_frame, f.end_frame, f.position * [0.7, 1.2, 1], 0) for f in fps_h]
    return T, support, fps_h, fps_r


def test_projection_zmp_blends_inside_double_support():
    """Default placement: the double<->single connections lie inside the double support, so in
    every single-support frame the desired ZMP is exactly the support-foot centre (a centred blend
    leaves it between the feet while one foot is down)."""
    T, support, fps_h, fps_r = _two_step_case()
    p_h = np.zeros((T, 2))
    p_h[:, 0] = np.linspace(-0.1, 1.1, T)
    z = project_zmp(p_h, support, fps_h, fps_r, RATE, blend_s=0.2)
    assert np.allclose(z.xy[60:140], fps_r[1].position[:2]) and np.allclose(z.xy[160:240], fps_r[2].position[:2])
    centred = blend_phase_changes(project_zmp(p_h, support, fps_h, fps_r, RATE, blend=False).xy, support, RATE, 0.2,
                                  inside_double=False)
    assert not np.allclose(centred[60:140], fps_r[1].position[:2])  # the old placement leaks into the stance
    step = np.linalg.norm(np.diff(z.xy, axis=0), axis=1)
    assert step.max() < 0.06  # 0.35 m crossed within the 0.2 s double support (measured 0.05)


def test_projection_zmp_phases_and_blend_continuity(monkeypatch):
    import retarget_ros.zmp_mapping as zm

    monkeypatch.setattr(zm, "BLEND_INSIDE_DOUBLE", False)  # the paper's centred blends
    T, support, fps_h, fps_r = _two_step_case()
    p_h = np.zeros((T, 2))
    p_h[:, 0] = np.linspace(-0.1, 1.1, T)
    p_h[:, 1] = 0.02 * np.sin(np.arange(T) / 7.0)
    raw = project_zmp(p_h, support, fps_h, fps_r, RATE, blend=False)
    z = project_zmp(p_h, support, fps_h, fps_r, RATE, blend_s=0.2)
    assert z.method == "projection" and z.xy.shape == (T, 2)
    # single support, away from the blends: the support-foot centre
    assert np.allclose(z.xy[100], fps_r[1].position[:2]) and np.allclose(z.xy[200], fps_r[2].position[:2])
    # double support, away from the blends: on the segment between the robot foot centres
    a, b = fps_r[1].position[:2], fps_r[2].position[:2]
    d = z.xy[150] - a
    cross = d[0] * (b - a)[1] - d[1] * (b - a)[0]
    assert abs(cross) < 1e-9
    # the raw mapping jumps at phase changes, the blended one is C1 (small steps, no spikes)
    assert np.max(np.linalg.norm(np.diff(raw.xy, axis=0), axis=1)) > 0.05
    step = np.linalg.norm(np.diff(z.xy, axis=0), axis=1)
    assert step.max() < 0.035  # 0.35 m in a 0.2 s double support: ~1.5x the mean step at the peak
    acc = np.linalg.norm(np.diff(z.xy, 2, axis=0), axis=1)
    assert acc.max() < 0.2 * np.max(np.linalg.norm(np.diff(raw.xy, axis=0), axis=1))  # no velocity jumps


def test_blend_is_cubic_hermite_matching_ends():
    T = 100
    xy = np.zeros((T, 2))
    xy[50:] = [1.0, 0.0]
    support = np.full(T, LEFT, np.int8)
    support[50:] = RIGHT
    out = blend_phase_changes(xy, support, 100.0, 0.2)
    assert np.allclose(out[:39], 0) and np.allclose(out[61:], [1, 0])
    assert np.all(np.diff(out[:, 0]) >= -1e-12)  # monotone
    assert abs(out[49, 0] + out[50, 0] - 1.0) < 0.06  # symmetric around the change


def test_nakaoka_baseline_shape():
    _, support, _, fps_r = _two_step_case()
    z = nakaoka_zmp(support, fps_r, RATE)
    assert z.method == "nakaoka"
    assert np.allclose(z.xy[100], fps_r[1].position[:2])
    ds = np.arange(140, 160)  # right -> left double support
    start, end = fps_r[1].position[:2], fps_r[2].position[:2]
    s = (z.xy[ds] - start) @ (end - start) / np.dot(end - start, end - start)
    assert np.all(np.diff(s) > 0) and s[0] < 0.05 and s[-1] > 0.95
    # third order with zero end velocities: slow at the ends, fast in the middle
    ds_v = np.diff(s)
    assert ds_v[0] < ds_v[len(ds_v) // 2] and ds_v[-1] < ds_v[len(ds_v) // 2]
    # initial double support starts at the midpoint of the feet
    assert np.allclose(z.xy[0], 0.5 * (fps_r[0].position[:2] + fps_r[1].position[:2]), atol=0.02)


# ------------------------------------------------------------------ whole kinematic mapping

def _check(res, robot, tag, slide_mm=5.0, floor_mm=5.0):
    rep = res.report
    m = res.motion
    print(f"{tag}: {rep.summary()}")
    assert m.q_joints.shape == (rep.frames, robot.nj) and m.frame_count == rep.frames
    assert np.all(np.isfinite(m.q_joints)) and np.all(np.isfinite(m.zmp_desired.xy))
    assert rep.position_limit_violations == 0
    assert np.all(robot.joints_within_limits(m.q_joints))
    # velocity violations are counted honestly (independent recount)
    qd = np.abs(np.diff(m.q_joints, axis=0)) * m.rate_hz
    assert rep.velocity_limit_violations == int(np.count_nonzero(qd > robot.v_max * (1 + 1e-6)))
    assert rep.stance_slide_max_m * 1000 < slide_mm, f"{tag}: stance slide {rep.stance_slide_max_m * 1000:.1f} mm"
    assert rep.stance_height_max_m * 1000 < floor_mm, f"{tag}: stance height {rep.stance_height_max_m * 1000:.1f} mm"
    assert m.actor_pelvis_scaled is not None and m.actor_pelvis_scaled.shape == (rep.frames, 3)
    assert m.footprints and all(f.position[2] == 0.0 for f in m.footprints)


@pytest.mark.parametrize("name", ["g1", "talos"])
def test_synthetic_walk(name):
    robot = RobotModel.load(name)
    lm, zmp, _ = walk(rate_hz=120.0)
    res = map_kinematic(lm, robot, ZmpTrajectory(zmp, lm.rate_hz, "human-model"), KinematicOptions(clip="synthetic"))
    _check(res, robot, f"synthetic/{name}")
    assert res.report.unreachable_frames == 0
    assert res.report.hand_error_p95_mm < 40
    assert len(res.motion.footprints) == 6
    # Eq. 2: the robot step length is the human's scaled by K
    left = [f for f in res.motion.footprints if f.foot == "left"]
    assert np.isclose(left[1].position[0] - left[0].position[0], res.report.k_scale * 0.25, atol=0.01)
    # resampling option
    res100 = map_kinematic(lm, robot, ZmpTrajectory(zmp, lm.rate_hz), KinematicOptions(rate_hz=100.0))
    assert res100.motion.rate_hz == 100.0 and abs(res100.motion.duration_s - res.motion.duration_s) < 0.02
    # the swing-floor check sees a swing foot pushed into the floor (the base lowered 5 cm)
    from dataclasses import replace

    from retarget_ros.kinematic_mapping import swing_floor_depth

    assert swing_floor_depth(robot, res.motion).max() == pytest.approx(res.report.swing_below_floor_max_m)
    sunk = replace(res.motion, pelvis_position=res.motion.pelvis_position - np.array([0.0, 0.0, 0.05]))
    assert swing_floor_depth(robot, sunk).max() > res.report.swing_below_floor_max_m + 0.02


def test_heel_rise_is_measured_at_the_toe_edge_it_pivots_on():
    """A stance sole pivoting on its toe edge before a lift-off (heel_rise_s) lifts its centre by
    design: the stance bound is checked where the sole touches, the toe edge, so a planned heel
    rise is not reported as a slide; a sole that really leaves its footprint still is."""
    from dataclasses import replace

    from retarget_ros.kinematic_mapping import sole_poses, stance_errors
    from retarget_ros.lower_body import LowerBodyOptions

    robot = RobotModel.load("g1")
    lm, zmp, _ = walk(rate_hz=120.0)
    opts = KinematicOptions(clip="synthetic", lower=replace(LowerBodyOptions(), heel_rise_s=0.15))
    res = map_kinematic(lm, robot, ZmpTrajectory(zmp, lm.rate_hz, "human-model"), opts)
    assert res.lower.heel_rise_frames > 10
    m = res.motion
    pos, _ = sole_poses(robot, m)
    centre_rise = max(float(np.max(pos[fp.start_frame:fp.end_frame + 1, FEET.index(fp.foot), 2] - fp.position[2]))
                      for fp in m.footprints)
    assert centre_rise > 0.01  # the sole centres do rise: a centre-based check would fail
    _check(res, robot, "synthetic heel rise")
    # the whole robot 2 cm up: every stance contact, the toe edges included, is off the floor
    lifted = replace(m, pelvis_position=m.pelvis_position + np.array([0.0, 0.0, 0.02]))
    assert 0.02 - 1e-6 < stance_errors(robot, lifted)[1] < 0.02 + res.report.stance_height_max_m + 1e-6


# ------------------------------------------------------------------ real data

CLIPS = {  # name: (file, first frame, last frame + 1): trimmed to stay fast
    "salsa": ("dance/cmu_60_01_salsa.bvh", 0, 600),
    "modern_dance": ("dance/cmu_05_02_modern_dance.amc", 600, 1123),
    "functional_walk": ("forceplates/FunctionalWalk.c3d", 0, None),
}


@pytest.fixture(scope="module")
def real_landmarks():
    d = real_data_dir()
    if d is None:
        msg = "real mocap data not found (set RETARGET_DATA_DIR or provide ../shared/data)"
        print(f"SKIP: {msg}")
        pytest.skip(msg)
    try:
        from retarget_ros.human_skeleton import HumanLandmarks
        from retarget_ros.importers import load_motion
    except ImportError as exc:
        print(f"SKIP: importers / human_skeleton not available: {exc}")
        pytest.skip(str(exc))
    out = {}
    for name, (rel, a, b) in CLIPS.items():
        path = d / rel
        if not path.is_file():
            continue
        motion = load_motion(path)
        lm = HumanLandmarks.from_motion(motion)
        b = lm.frame_count if b is None else b
        # actor ZMP: force-plate COP where loaded, else the pelvis ground projection (a stand-in
        # for the simplified human model, enough for the kinematic checks)
        zmp = lm.positions["pelvis"][:, :2].copy()
        if motion.has_force_plates:
            cop = motion.net_cop()[:, :2]
            ok = np.all(np.isfinite(cop), axis=1)
            zmp[ok] = cop[ok]
        out[name] = (lm.slice(a, b), ZmpTrajectory(zmp[a:b], lm.rate_hz, "test-proxy"))
    return out


@pytest.mark.parametrize("robot_name", ["g1", "talos"])
@pytest.mark.parametrize("clip", list(CLIPS))
def test_real_clip(real_landmarks, clip, robot_name):
    if clip not in real_landmarks:
        print(f"SKIP: {clip} not in the data folder")
        pytest.skip(f"{clip} missing")
    lm, zmp = real_landmarks[clip]
    robot = RobotModel.load(robot_name)
    res = map_kinematic(lm, robot, zmp, KinematicOptions(clip=clip))
    _check(res, robot, f"{clip}/{robot_name}")
    print(f"  hand error mean {res.report.hand_error_mean_mm:.1f} mm, p95 {res.report.hand_error_p95_mm:.1f} mm; "
          f"velocity violations {res.report.velocity_limit_violations} {res.report.velocity_violations_by_joint}")


# ------------------------------------------------------------------ post-IK smoothing, step limits

def test_smooth_swing_joints_keeps_stance_and_removes_jumps():
    from retarget_ros.lower_body import smooth_swing_joints

    rate = 100.0
    T = 200
    t = np.arange(T) / rate
    q = np.column_stack([0.3 * np.sin(2 * np.pi * 0.5 * t), np.zeros(T)])
    stance = np.ones(T, bool)
    stance[60:140] = False  # one swing
    q[100:, 1] = 0.4  # an IK jump between two nearest-reachable solutions mid-swing
    q[100:140, 1] += 0.05 * np.sin(np.arange(40))  # and chatter
    out = smooth_swing_joints(q, stance, rate, 2.0, 0.2, np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    assert np.array_equal(out[stance], q[stance])  # stance frames untouched
    acc_in = np.abs(np.diff(q[55:145, 1], 2)).max() * rate ** 2
    acc_out = np.abs(np.diff(out[55:145, 1], 2)).max() * rate ** 2
    assert acc_out < 0.05 * acc_in
    # continuous at lift-off and touch-down (no new jump at the contact switches)
    assert abs(out[60, 1] - q[59, 1]) < 0.01 and abs(out[139, 1] - q[140, 1]) < 0.01
    # only around the masked frames
    where = np.zeros(T, bool)
    where[62:64] = True
    part = smooth_swing_joints(q, stance, rate, 2.0, 0.2, where=where)
    assert np.allclose(part[110:140], q[110:140])


def test_map_footprints_step_limits():
    from retarget_ros.lower_body import map_footprints

    fps = [Footprint("left", 0, 99, [0.0, 0.1, 0.0], 0.0), Footprint("right", 50, 199, [0.3, -0.9, 0.0], 0.0)]
    k = np.ones(3)
    free = map_footprints(fps, k, 0.2, 0.2)
    assert np.isclose(free[1].position[1] - free[0].position[1], -1.0)
    clamped = []
    lim = map_footprints(fps, k, 0.2, 0.2, max_lateral=0.5, max_forward=0.2, clamped=clamped)
    d = lim[1].position - lim[0].position
    assert np.isclose(d[1], -0.5) and np.isclose(d[0], 0.2) and clamped == [1]


def test_pelvis_descent_limited_and_reported():
    """A deep squat (the actor's pelvis at 45 % of its standing height) is limited to the robot's
    floor (0.8 x its initial pelvis height) and reported; off restores Eq. 5."""
    from retarget_ros.lower_body import LowerBodyOptions

    robot = RobotModel.load("g1")
    lm, zmp, _ = walk(rate_hz=100.0)
    T = len(lm.positions["pelvis"])
    s = np.clip(np.minimum(np.arange(T) - 20, T - 20 - np.arange(T)) / 30.0, 0.0, 1.0)
    squat = 0.55 * lm.positions["pelvis"][:, 2].max() * (s * s * (3 - 2 * s))
    for name in list(lm.positions):  # everything above the knees goes down
        if not name.startswith(("knee", "ankle", "heel", "toe")):
            lm.positions[name] = lm.positions[name].copy()
            lm.positions[name][:, 2] -= squat
    res = map_kinematic(lm, robot, ZmpTrajectory(zmp, lm.rate_hz), KinematicOptions(clip="squat"))
    off = map_kinematic(lm, robot, ZmpTrajectory(zmp, lm.rate_hz),
                        KinematicOptions(clip="squat", lower=LowerBodyOptions(min_pelvis_height_fraction=None)))
    floor = 0.8 * robot.pelvis_height_initial
    assert res.lower.squat_limited_frames > 0 and any("descent limited" in n for n in res.report.notes)
    assert res.lower.pelvis_scaled[:, 2].min() > off.lower.pelvis_scaled[:, 2].min() + 0.05
    assert res.lower.pelvis_scaled[:, 2].min() > floor - 1e-9
    assert off.lower.squat_limited_frames == 0


def test_wide_salsa_stance_tilts_the_foot_instead_of_sliding(real_landmarks):
    """The salsa's wide, deep stances (5.3-7.7 s) put the G1 ankle roll at its limit: the legs
    cannot hold the soles flat on their footprints. Re-solved position first (plant_stance_feet)
    the soles stay on their footprints and tilt; without that pass they slide."""
    from dataclasses import replace

    from retarget_ros.human_skeleton import HumanLandmarks
    from retarget_ros.importers import load_motion

    if "salsa" not in real_landmarks:
        pytest.skip("salsa missing")
    motion = load_motion(real_data_dir() / CLIPS["salsa"][0])
    lm = HumanLandmarks.from_motion(motion).slice(540, 1000)
    zmp = ZmpTrajectory(lm.positions["pelvis"][:, :2].copy(), lm.rate_hz, "test-proxy")
    robot = RobotModel.load("g1")
    planted = map_kinematic(lm, robot, zmp, KinematicOptions(clip="salsa-lunges"))
    opts = KinematicOptions(clip="salsa-lunges")
    opts = replace(opts, lower=replace(opts.lower, stance_plant_rot_weight=None))
    sliding = map_kinematic(lm, robot, zmp, opts)
    print(f"planted: {planted.report.summary()}\nsliding: {sliding.report.summary()}")
    assert planted.lower.stance_replanted_frames > 0
    assert sliding.report.stance_slide_max_m > 0.02  # the stance is really out of the flat-foot workspace
    assert planted.report.stance_slide_max_m < 0.005 and planted.report.stance_height_max_m < 0.005
    assert planted.report.stance_tilt_max_rad > sliding.report.stance_tilt_max_rad - 1e-6
    assert planted.report.position_limit_violations == 0


@pytest.mark.parametrize("robot_name", ["g1", "talos"])
def test_the_whole_salsa_keeps_every_stance_sole_on_its_footprint(real_landmarks, robot_name):
    """Issue 5's stance bound on the hardest clip, whole, at the pipeline's 100 Hz: every stance
    sole within 5 mm of its footprint and of the floor, no joint past a limit. The deep squat at
    6.8-7.3 s has both Talos legs at the edge of their reach: a leg IK change (the active set of
    commit 1d35b4f, reverted) left the right sole 26 mm off there while every trimmed clip still
    passed."""
    from retarget_ros.human_skeleton import HumanLandmarks
    from retarget_ros.importers import load_motion

    if "salsa" not in real_landmarks:
        pytest.skip("salsa missing")
    lm = HumanLandmarks.from_motion(load_motion(real_data_dir() / CLIPS["salsa"][0]))
    zmp = ZmpTrajectory(lm.positions["pelvis"][:, :2].copy(), lm.rate_hz, "test-proxy")
    res = map_kinematic(lm, RobotModel.load(robot_name), zmp, KinematicOptions(clip="salsa", rate_hz=100.0))
    rep = res.report
    print(rep.summary())
    assert rep.stance_slide_max_m < 0.005 and rep.stance_height_max_m < 0.005
    assert rep.position_limit_violations == 0 and rep.velocity_limit_violations == 0
    # the floor move at 5.9-7.9 s: the actor's CoM half a metre off its only stance foot
    (start, end, distance), = rep.actor_off_feet_windows
    assert 5.8 < start < 6.0 and 7.7 < end < 8.0 and distance > 0.4
    assert rep.actor_off_feet_frames == pytest.approx((end - start) * 100.0 + 1, abs=1)
    assert any("not standing on its feet alone" in n for n in rep.notes)


@pytest.mark.parametrize("clip", ["modern_dance", "functional_walk"])
def test_a_dance_and_a_walk_on_their_feet_have_no_actor_off_feet_window(real_landmarks, clip):
    """Walking leaves the stance foot's hull by up to 0.29 m before each heel strike, for at most
    0.11 s, and the modern dance by 0.23 m for 0.13 s (measured): no window of
    support_phases.actor_off_feet, whose 0.2 s minimum is for that."""
    from retarget_ros.human_skeleton import HumanLandmarks
    from retarget_ros.importers import load_motion

    lm = HumanLandmarks.from_motion(load_motion(real_data_dir() / CLIPS[clip][0]))
    zmp = ZmpTrajectory(lm.positions["pelvis"][:, :2].copy(), lm.rate_hz, "test-proxy")
    rep = map_kinematic(lm, RobotModel.load("g1"), zmp, KinematicOptions(clip=clip, rate_hz=100.0)).report
    assert rep.actor_off_feet_windows == [] and rep.actor_off_feet_frames == 0


def test_short_stance_the_legs_cannot_meet_is_moved_where_they_put_the_sole(real_landmarks):
    """The salsa's 6-frame stance at 6.90 s (100 Hz; the glide rule makes it) is out of the Talos
    right leg's reach: with short_stance_move_s its footprint moves to where the leg puts the sole
    and the largest stance slide and height (both on it) drop."""
    from dataclasses import replace

    from retarget_ros.human_skeleton import HumanLandmarks
    from retarget_ros.importers import load_motion

    if "salsa" not in real_landmarks:
        pytest.skip("salsa missing")
    lm = HumanLandmarks.from_motion(load_motion(real_data_dir() / CLIPS["salsa"][0]))
    zmp = ZmpTrajectory(lm.positions["pelvis"][:, :2].copy(), lm.rate_hz, "test-proxy")
    robot = RobotModel.load("talos")
    from retarget_ros.lower_body import LowerBodyOptions

    # with the pelvis heading rate-limited (the default) that stance is within reach
    opts = KinematicOptions(clip="salsa", rate_hz=100.0,
                            lower=LowerBodyOptions(heading_rate_fraction=None, leg_velocity_fraction=None))
    off = map_kinematic(lm, robot, zmp, opts)
    on = map_kinematic(lm, robot, zmp, replace(opts, lower=replace(opts.lower, short_stance_move_s=0.1)))
    assert off.lower.short_stances_moved == 0 and on.lower.short_stances_moved > 0
    assert on.report.stance_slide_max_m < off.report.stance_slide_max_m - 0.001
    assert on.report.stance_height_max_m < off.report.stance_height_max_m - 0.001


def test_swing_low_pass_sinks_the_walk_swing_and_the_cartesian_lift_raises_it(real_landmarks):
    """The joint-space swing low-pass (smooth_swing_hz) flattens FunctionalWalk's swings on the G1
    until the sole corners go below the floor; without the lift the report counts many such
    frames, with the Cartesian lift (swing_lift_sunk_soles, off by default: it costs planned ZMP)
    most low-passed soles are raised back above the floor, and no joint-velocity violation is
    added."""
    from dataclasses import replace

    if "functional_walk" not in real_landmarks:
        pytest.skip("functional_walk missing")
    lm, zmp = real_landmarks["functional_walk"]
    robot = RobotModel.load("g1")
    opts = KinematicOptions(clip="walk")
    sunk = map_kinematic(lm, robot, zmp, opts)
    lifted = map_kinematic(lm, robot, zmp, replace(opts, lower=replace(opts.lower, swing_lift_sunk_soles=True)))
    print(f"lifted: {lifted.report.summary()}\nsunk: {sunk.report.summary()}")
    assert sunk.report.swing_below_floor_frames > 50
    assert lifted.lower.swing_lifted_frames > 0
    assert lifted.report.swing_below_floor_frames < 0.25 * sunk.report.swing_below_floor_frames
    assert lifted.report.velocity_limit_violations <= sunk.report.velocity_limit_violations


def test_the_pirouette_is_taken_out_of_the_actor_and_the_hip_yaws_stay_near_their_rate(real_landmarks):
    """The CMU modern dance turns on the ball of a loaded foot (5.0-5.9 s). Mapped with planted
    soles, that turn went into the stance hip yaws (Talos: up to 10 x their velocity limit) and
    one-frame re-footings. With the pivot taken out of the actor the robot faces another way after
    it, and its feet stay on their footprints."""
    if "modern_dance" not in real_landmarks:
        pytest.skip("modern_dance missing")
    lm, zmp = real_landmarks["modern_dance"]
    robot = RobotModel.load("talos")
    from retarget_ros.lower_body import LowerBodyOptions

    # the legs' velocity limit (default) would hide what the pivot does to the hip yaws: off in both
    lower = LowerBodyOptions(leg_velocity_fraction=None)
    kept = map_kinematic(lm, robot, zmp, KinematicOptions(clip="modern_dance", pivots=None, lower=lower))
    res = map_kinematic(lm, robot, zmp, KinematicOptions(clip="modern_dance", lower=lower))
    _check(res, robot, "modern_dance/talos pivots out")
    rep = res.report
    assert kept.report.pivot_frames == 0 and rep.pivot_frames > 50
    assert rep.pivot_turn_removed_rad > 3.0  # most of the pirouette's turn
    assert any("turns on a supporting foot taken out" in n for n in rep.notes)
    assert rep.velocity_limit_violations < 0.5 * kept.report.velocity_limit_violations, (
        rep.velocity_limit_violations, kept.report.velocity_limit_violations)
    # and the robot ends facing away from the actor by what was taken out
    assert abs(res.motion.footprints[-1].yaw - kept.motion.footprints[-1].yaw) > 1.0


def test_rate_limited_path_keeps_rate_and_band_and_flags_what_it_cannot_meet():
    from retarget_ros.filters import rate_limited_path

    t = np.arange(200) / 100.0
    want = np.where(t < 1.0, 0.0, 1.0)  # a step: faster than any rate
    lo, hi = np.full(200, -np.inf), np.full(200, np.inf)
    lo[150:160] = hi[150:160] = 0.2  # pinned frames the path must reach in time
    path, bad = rate_limited_path(want, lo, hi, 0.02)
    assert np.abs(np.diff(path)).max() <= 0.02 + 1e-12
    assert np.allclose(path[150:160], 0.2) and not bad.any()
    assert path[140] <= 0.4 + 1e-9 and path[110] > 0.15  # rises, then caps early to meet the pins
    assert abs(path[-1] - 1.0) < 1e-9 and abs(path[0]) < 1e-12  # and follows the desired where it can
    lo[100] = hi[100] = 5.0  # unreachable from the neighbours at this rate
    _, bad = rate_limited_path(want, lo, hi, 0.02)
    assert bad.any()


def test_fast_pelvis_twist_is_slowed_to_the_hip_yaw_rate_and_reported():
    """The actor's pelvis twists at up to 7.5 rad/s (Talos' hip yaw joints turn at 3.87 rad/s):
    with heading_rate_fraction the robot's heading is slowed (reported as not followed) and no hip yaw joint goes
    over its velocity limit, the stance feet stay on their footprints; without the limit the
    stance hip yaw joints follow the twist above their limit."""
    from retarget_ros.lower_body import LowerBodyOptions, rot_z_all

    robot = RobotModel.load("talos")
    lm, zmp, _ = walk(rate_hz=100.0)
    T = len(lm.positions["pelvis"])
    twist = 0.6 * np.sin(2 * np.pi * 2.0 * np.arange(T) / 100.0)
    lm.rotations["pelvis"] = np.einsum("tij,tjk->tik", rot_z_all(twist), lm.rotations["pelvis"])
    yaw_ids = [robot.leg_joint_ids[f][robot.leg_yaw_joint(f)[0]] for f in ("left", "right")]

    def yaw_rate_ratio(res):
        q = res.motion.q_joints[:, yaw_ids]
        return np.abs(np.diff(q, axis=0)).max() * 100.0 / robot.v_max[yaw_ids].min()

    res = map_kinematic(lm, robot, ZmpTrajectory(zmp, lm.rate_hz),
                        KinematicOptions(clip="twist", lower=LowerBodyOptions(heading_rate_fraction=0.8, leg_velocity_fraction=None)))
    off = map_kinematic(lm, robot, ZmpTrajectory(zmp, lm.rate_hz),
                        KinematicOptions(clip="twist", lower=LowerBodyOptions(heading_rate_fraction=None, leg_velocity_fraction=None)))
    assert yaw_rate_ratio(off) > 1.3
    assert yaw_rate_ratio(res) < 1.0
    rep = res.report
    assert rep.heading_limited_frames > 0 and rep.not_followed_frames >= rep.heading_limited_frames
    assert off.report.heading_limited_frames == 0
    assert rep.stance_slide_max_m < 0.005 and rep.stance_height_max_m < 0.005


def test_leg_joints_held_to_their_velocity_limits_and_the_slowed_frames_reported():
    """The same twist at 7.5 rad/s with leg_velocity_fraction: no leg joint goes over its velocity
    limit, the frames where the legs were slowed are reported (and counted as not followed),
    and the stance soles stay on their footprints (the pelvis lags instead)."""
    from retarget_ros.lower_body import LowerBodyOptions, rot_z_all

    robot = RobotModel.load("talos")
    lm, zmp, _ = walk(rate_hz=100.0)
    T = len(lm.positions["pelvis"])
    twist = 0.6 * np.sin(2 * np.pi * 2.0 * np.arange(T) / 100.0)
    lm.rotations["pelvis"] = np.einsum("tij,tjk->tik", rot_z_all(twist), lm.rotations["pelvis"])
    legs = np.concatenate([robot.leg_joint_ids[f] for f in ("left", "right")])

    def leg_rate_ratio(res):
        return (np.abs(np.diff(res.motion.q_joints[:, legs], axis=0)) * 100.0 / robot.v_max[legs]).max()

    # the heading rate limit (default) would slow the twist itself: off, to see the legs' limit
    res = map_kinematic(lm, robot, ZmpTrajectory(zmp, lm.rate_hz), KinematicOptions(
        clip="twist", lower=LowerBodyOptions(leg_velocity_fraction=1.0, heading_rate_fraction=None)))
    off = map_kinematic(lm, robot, ZmpTrajectory(zmp, lm.rate_hz), KinematicOptions(
        clip="twist", lower=LowerBodyOptions(leg_velocity_fraction=None, heading_rate_fraction=None)))
    assert leg_rate_ratio(off) > 1.3 and off.report.velocity_limited_frames == 0
    assert leg_rate_ratio(res) <= 1.0 + 1e-9 and res.report.velocity_limit_violations == 0
    rep = res.report
    assert rep.velocity_limited_frames > 0 and rep.not_followed_frames >= rep.velocity_limited_frames
    assert rep.stance_slide_max_m < 0.005 and rep.stance_height_max_m < 0.005


def test_heel_rise_pivots_about_the_toe_edge_only_in_the_double_support_before_lift_off():
    """lower_body.heel_rise: the sole turns about its fixed toe edge, eased in over the double
    support before the lift-off (capped by the pivot rate), and stays flat in single support."""
    from retarget_ros.lower_body import heel_rise

    T, L = 40, 0.2
    own = np.where(np.arange(T) < 20, 0, -1)  # stance 0..19, then swing
    other = np.where((np.arange(T) >= 10) & (np.arange(T) < 35), 1, -1)  # the other foot down from 10
    pos = np.tile([0.3, 0.1, 0.0], (T, 1))
    R = np.tile(np.eye(3), (T, 1, 1))
    human = np.tile(np.eye(3), (T, 1, 1))
    c, s = np.cos(0.4), np.sin(0.4)
    human[20:] = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # the actor's heel is up at lift-off
    angle = heel_rise(pos, R, own, other, human, 100.0, L, 0.15, 0.5, max_rate=4.0)
    assert np.all(angle[:10] == 0) and np.all(angle[20:] == 0) and np.all(np.diff(angle[10:20]) >= 0)
    assert angle[19] == pytest.approx(4.0 * 10 / 100.0 / 1.5)  # the rate cap, below the actor's 0.4 rad
    toe = pos + np.einsum("tij,j->ti", R, [0.5 * L, 0.0, 0.0])
    np.testing.assert_allclose(toe[:20], np.tile([0.4, 0.1, 0.0], (20, 1)), atol=1e-12)
    assert pos[19, 2] > 0.02  # the sole centre rose with the heel
    np.testing.assert_allclose(pos[:10], np.tile([0.3, 0.1, 0.0], (10, 1)))
