"""QoS of the fleet topics (imports rclpy). See docs/FLEET.md for the contract."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: ``/map``: reliable, transient local, depth 1 (late joiners get the map).
MAP = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: ``observation`` and ``goal``: reliable, transient local, depth 1 (a restarted planner gets the
#: current step's observation at once).
LATCHED = MAP
#: ``move``: reliable, volatile. The world's reader keeps 4 samples: DDS holds (and reassembles)
#: at most that many per move topic before the world takes them, so a flood of large samples
#: costs a bounded amount of memory (measured: 100 x 5 MiB on one topic, +8 MiB peak; with 256,
#: +246 MiB). A flood can then push a real move out before the world takes it; the world asks
#: again (``reask_s``) and the planner sends the same move again, so that costs time, not the step.
MOVE_WRITER = QoSProfile(depth=8, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
MOVE_READER = QoSProfile(depth=4, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
#: ``/fleet/throughput`` and ``/fleet/metrics``: reliable, transient local, depth 1.
FLEET = MAP
#: A planner's reader of ``/map``, ``observation`` and ``goal``: as :data:`LATCHED`, but depth 16.
#: On a keyless topic KEEP_LAST holds ``depth`` samples of *all* writers together, so with depth 1
#: one sample from another writer that lands before the executor takes the real one replaces it
#: (measured: a forged observation sent right after step 0's made robot 7 miss it, and with
#: deadline 0 the fleet waited for ever). A late joiner still gets only each writer's last sample.
LATCHED_READER = QoSProfile(depth=16, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
