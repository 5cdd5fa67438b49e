"""rsr_ros: near-optimal reactive synthesis incorporating runtime information.

The core (game, gr1, check, optimal, costs, polytopes, switching, belief, domains,
sim, logs) is plain Python with numpy/scipy; only ``rsr_ros.nodes`` imports rclpy.
"""
__version__ = '0.1.0'
