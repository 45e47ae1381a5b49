"""visualization_msgs/MarkerArray of a stick figure: named points and bones (human or robot)."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray


def stick_figure(points: np.ndarray, bones: list[tuple[int, int]], stamp, ns: str, frame_id: str = "world",
                 color=(0.2, 0.6, 1.0), offset=(0.0, 0.0, 0.0)) -> MarkerArray:
    ok = np.isfinite(points).all(axis=1)
    shifted = points + np.asarray(offset, float)
    joints = Marker(ns=ns, id=0, type=Marker.SPHERE_LIST, action=Marker.ADD)
    joints.header.stamp, joints.header.frame_id = stamp, frame_id
    joints.scale.x = joints.scale.y = joints.scale.z = 0.04
    joints.color = ColorRGBA(r=color[0], g=color[1], b=color[2], a=1.0)
    joints.pose.orientation.w = 1.0
    joints.points = [Point(x=p[0], y=p[1], z=p[2]) for p in shifted[ok].tolist()]
    lines = Marker(ns=ns, id=1, type=Marker.LINE_LIST, action=Marker.ADD)
    lines.header = joints.header
    lines.scale.x = 0.015
    lines.color = ColorRGBA(r=0.9, g=0.9, b=0.9, a=1.0)
    lines.pose.orientation.w = 1.0
    for a, b in bones:
        if ok[a] and ok[b]:
            lines.points += [Point(x=float(shifted[a, 0]), y=float(shifted[a, 1]), z=float(shifted[a, 2])),
                             Point(x=float(shifted[b, 0]), y=float(shifted[b, 1]), z=float(shifted[b, 2]))]
    return MarkerArray(markers=[joints, lines])
