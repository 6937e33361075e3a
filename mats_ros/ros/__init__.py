"""The ROS 2 fleet: world-simulator node, planner nodes, message contract, fleet launcher.

Only ``world_node``, ``planner_node``, ``qos`` and ``fleet_cli.run`` import rclpy; the payload
codecs, schemas, step collection, metrics and the fleet adapter are plain Python.
"""
