"""Stress from mount forces, streaming rainflow, mean-stress corrections, S-N, Miner damage and
life, spectral cross-check. Pure numpy/scipy: nothing here imports rclpy except ``nodes``.
"""
