"""Road profiles, bond-graph vehicle models, exact discrete-time simulation, modal analysis and
the component on its mounts. Pure numpy/scipy: nothing here imports rclpy except ``nodes``.
"""
