"""Stage metrics on /pipeline/metrics: std_msgs/String holding JSON {stage, clip, metrics}.
Latched, so the orchestrator and the output bag see every stage's figures."""

from __future__ import annotations

import json

import numpy as np
from std_msgs.msg import String

from .qos import LATCHED

TOPIC = "/pipeline/metrics"


def _default(v):
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)


def metrics_publisher(node):
    return node.create_publisher(String, TOPIC, LATCHED)


def metrics_message(stage: str, clip: str, metrics: dict) -> String:
    return String(data=json.dumps({"stage": stage, "clip": clip, "metrics": metrics}, default=_default))


def parse_metrics(msg_data: str) -> dict:
    return json.loads(msg_data)
