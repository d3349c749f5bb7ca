"""Headless learning stack of InterScene: MuJoCo vectorised environments, tasks, PPO + AMP.

Never imports rclpy. Entry point: ``python -m interscene_training train|eval|bench|export``.
"""
