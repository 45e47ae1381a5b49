"""ROS glue shared by the nodes and tools: message conversions and the node runner."""
