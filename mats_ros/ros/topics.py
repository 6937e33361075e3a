"""Topic names of the fleet contract (relative names resolve in the robot's namespace)."""

MAP = "/map"
THROUGHPUT = "/fleet/throughput"
METRICS = "/fleet/metrics"


def robot_namespace(robot: int) -> str:
    return f"robot_{int(robot)}"


def robot_topic(robot: int, leaf: str) -> str:
    """``/robot_<i>/<leaf>`` for ``leaf`` in ``observation``, ``goal``, ``move``."""
    return f"/{robot_namespace(robot)}/{leaf}"
