"""mats_ros: decentralized lifelong multi-robot pathfinding with MATS-LP on ROS 2.

Layers (each imports only the ones listed before it):
``core`` -> ``policy`` -> ``planning`` -> ``eval`` -> ``ros``.
"""

__version__ = "0.1.0"
