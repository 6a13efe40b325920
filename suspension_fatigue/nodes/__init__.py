"""Nodes of the suspension_fatigue package: the node-graph runner and ``scene_markers``."""
