"""The node graph of retarget_ros: which module each node runs and which config files it reads."""

from __future__ import annotations

from pathlib import Path

from .config import config_dir, resolve_named
from .orchestrator import NodeSpec

# In data-flow order (the orchestrator starts them in this order and stops them in reverse).
NODE_MODULES = {
    "mocap_player": "retarget_ros.nodes.mocap_player",
    "human_zmp_estimator": "retarget_ros.nodes.human_zmp_estimator",
    "kinematic_mapper": "retarget_ros.nodes.kinematic_mapper",
    "dynamic_mapping_service": "retarget_ros.nodes.dynamic_mapping_service",
    "robot_bridge": "retarget_ros.nodes.robot_bridge",
    "balance_controller": "retarget_ros.nodes.balance_controller",
}
FRAME_CONSUMERS = ("human_zmp_estimator", "kinematic_mapper")
ROBOT_NODES = {"kinematic_mapper", "dynamic_mapping_service", "robot_bridge", "balance_controller"}
PRESET_NODES = ("kinematic_mapper", "dynamic_mapping_service", "balance_controller")  # a clip preset's lower-body options, dynamic options, balance gains


def graph_nodes(names: list[str] | None = None, source: str | None = None, robot: str = "g1",
                overrides: dict[str, dict] | None = None, graph_config: str | Path | None = None,
                preset: str | None = None) -> list[NodeSpec]:
    """NodeSpecs of the graph (``names``: a subset); ``preset``: config/presets/NAME.yaml (or a
    path) for the nodes it configures (retarget_ros.presets)."""
    names = list(NODE_MODULES) if not names else names
    unknown = [n for n in names if n not in NODE_MODULES]
    if unknown:
        raise ValueError(f"unknown node(s): {', '.join(unknown)} (known: {', '.join(NODE_MODULES)})")
    graph_yaml = Path(graph_config) if graph_config else config_dir() / "graph.yaml"
    robot_yaml = resolve_named("robots", robot)
    specs = []
    for name in names:
        files = [str(graph_yaml)]
        params = dict((overrides or {}).get(name, {}))
        if name in ROBOT_NODES:
            params.setdefault("robot", str(robot_yaml))
        if preset and name in PRESET_NODES:
            params.setdefault("preset", str(preset))
        if name == "mocap_player":
            if source:
                params["source"] = str(Path(source).resolve())
            # Its consumers in this graph: the replay waits until they are all matched.
            params.setdefault("min_subscribers", sum(n in names for n in FRAME_CONSUMERS))
        specs.append(NodeSpec(name=name, module=NODE_MODULES[name], params_files=files, params=params))
    return specs
