"""Direct foot-to-foot switches become a short double support (support_phases.switch_double_s)."""

from __future__ import annotations

import numpy as np

from retarget_ros.footprint import DOUBLE, LEFT, RIGHT, support_from_contacts
from retarget_ros.support_phases import SupportOptions, _insert_switch_double_support, detect_support


def _direct_switch(T=100, at=50):
    left = np.zeros(T, bool)
    right = np.zeros(T, bool)
    left[:at] = True
    right[at:] = True
    return {"left": left, "right": right}


def test_direct_switch_gets_a_double_support():
    c = _direct_switch()
    n = _insert_switch_double_support(c, 5)
    s = support_from_contacts(c["left"], c["right"])
    assert n == 1
    assert np.all(s[45:55] == DOUBLE)
    assert np.all(s[:45] == LEFT) and np.all(s[55:] == RIGHT)


def test_extension_never_closes_a_swing():
    # one direct switch (L single 27-29 -> R single 30-32); each foot's neighbouring swing is
    # 3 frames, shorter than the window: the double support takes all of it but its last frame
    T = 60
    left = np.zeros(T, bool)
    right = np.zeros(T, bool)
    left[:30] = True
    left[33:] = True
    right[:27] = True
    right[30:] = True
    c = {"left": left.copy(), "right": right.copy()}
    assert _insert_switch_double_support(c, 5) == 1
    assert c["left"][30:32].all() and not c["left"][32]
    assert c["right"][28:30].all() and not c["right"][27]


def test_chattering_switches_get_double_supports_where_there_is_room():
    T = 40
    left = np.zeros(T, bool)
    right = np.zeros(T, bool)
    left[:20] = True
    right[20] = True
    left[21] = True
    right[22:] = True  # L | R(1 frame) | L(1 frame) | R: three direct switches
    c = {"left": left.copy(), "right": right.copy()}
    assert _insert_switch_double_support(c, 3) == 3
    s = support_from_contacts(c["left"], c["right"])
    assert np.all(s[17:20] == DOUBLE) and np.all(s[22:25] == DOUBLE)
    assert s[20] == RIGHT and s[21] == LEFT  # the 1-frame stances stay (no swing is closed)
    assert not c["left"][20] and not c["right"][21]


def test_footprint_is_where_the_foot_was_seen_down():
    """Gliding feet (too fast to be at rest, low on the floor): the support goes straight from the
    lower foot to the other (the glide rule), as in the CMU pirouette. The switch gets a double
    support, and the added frames do not shift the footprints."""
    T = 200
    rate = 100.0
    t = np.arange(T) / rate
    sole = {"left": np.zeros((T, 3)), "right": np.zeros((T, 3))}
    sole["left"][:, 1], sole["right"][:, 1] = 0.1, -0.1
    for f in sole:
        sole[f][:, 0] = np.clip(t - 0.1, 0.0, 1.8)  # standing, then both gliding at 1 m/s (> v_off), standing
    sole["left"][:, 2] = np.where(t < 1.0, 0.01, 0.04)
    sole["right"][:, 2] = np.where(t < 1.0, 0.04, 0.01)
    R = {f: np.tile(np.eye(3), (T, 1, 1)) for f in sole}
    plain = detect_support(sole, R, rate, SupportOptions(floor_z=0.0, switch_double_s=0.0))
    assert plain.support[99] == LEFT and plain.support[100] == RIGHT  # a direct switch
    with_ds = detect_support(sole, R, rate, SupportOptions(floor_z=0.0, switch_double_s=0.1))
    assert np.all(with_ds.support[95:105] == DOUBLE)
    assert any("double support" in n for n in with_ds.notes)
    for foot in ("left", "right"):
        a = [f for f in plain.footprints if f.foot == foot]
        b = [f for f in with_ds.footprints if f.foot == foot]
        assert len(a) == len(b)
        for fa, fb in zip(a, b):
            assert np.allclose(fa.position, fb.position)
    assert [f for f in with_ds.footprints if f.foot == "right"][-1].start_frame == 95


def _mask(T, *ranges):
    m = np.zeros(T, bool)
    for a, b in ranges:
        m[a:b] = True
    return m


def test_a_one_frame_refooting_is_lengthened_into_its_stances_while_the_other_foot_is_down():
    from retarget_ros.support_phases import _lengthen_short_swings

    T = 60
    # left: stance, a one-frame swing at 30, stance; right down all along
    c = {"left": _mask(T, (0, 30), (31, T)), "right": _mask(T, (0, T))}
    assert _lengthen_short_swings(c, 8) == 1
    swing = np.flatnonzero(~c["left"])
    assert len(swing) == 8 and swing[0] == 26 and swing[-1] == 33  # grown on both sides alike
    assert c["right"].all()  # the other foot untouched
    # where the other foot is up, the swing cannot grow (that would be a flight)
    c = {"left": _mask(T, (0, 30), (31, T)), "right": _mask(T, (28, T))}
    _lengthen_short_swings(c, 8)
    swing = np.flatnonzero(~c["left"])
    assert swing[0] == 28 and len(swing) == 8
    assert np.all(c["left"] | c["right"])
    # a stance used up joins the swings beside it: a 2-frame stance between two one-frame swings
    c = {"left": _mask(T, (0, 20), (21, 23), (24, T)), "right": _mask(T, (0, T))}
    _lengthen_short_swings(c, 8)
    runs_of_swing = np.flatnonzero(np.diff(np.concatenate([[1], c["left"].astype(int), [1]])) != 0)
    assert len(runs_of_swing) == 2  # one swing left
    assert (~c["left"]).sum() >= 8
    # long swings and swings at the clip ends are left alone
    c = {"left": _mask(T, (0, 10), (30, 59)), "right": _mask(T, (0, T))}
    before = c["left"].copy()
    assert _lengthen_short_swings(c, 8) == 0 and np.array_equal(c["left"], before)
