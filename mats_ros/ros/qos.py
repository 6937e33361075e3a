"""QoS of the fleet topics (imports rclpy). See docs/FLEET.md for the contract."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: ``/map``: reliable, transient local, depth 1 (late joiners get the map).
MAP = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: ``observation`` and ``goal``: reliable, transient local, depth 1 (a restarted planner gets the
#: current step's observation at once).
LATCHED = MAP
#: ``move``: reliable, volatile. The world reads with a deep queue so bursts are counted, not lost.
MOVE_WRITER = QoSProfile(depth=8, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
MOVE_READER = QoSProfile(depth=256, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
#: ``/fleet/throughput`` and ``/fleet/metrics``: reliable, transient local, depth 1.
FLEET = MAP
