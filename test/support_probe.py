"""A third-party process on a fleet's DDS domain, for tests. Not a test module.

``python support_probe.py goals ROBOT HZ SECONDS``: publishes goal-assignment payloads on
``/robot_<ROBOT>/goal`` at HZ for SECONDS (the planner must keep serving such callbacks); prints
``{"matched": true}`` on stdout once a subscriber (the planner) has matched, so a test can start
the world only when the flood really reaches the planner.
``python support_probe.py metrics SECONDS``: prints every ``/fleet/metrics`` payload it
receives as one line on stdout, for SECONDS, and ``{"matched": true}`` once the world's writer is
in the graph (a test then starts the planners, so no step passes unseen).
``python support_probe.py replay ROBOT STEP SECONDS``: reads ``/robot_<ROBOT>/observation`` and,
from 0.3 s after the observation of step STEP came, publishes that very payload again every
0.5 s (what the world does when it asks again; a planner that has not answered yet takes it as
the observation itself); prints ``{"replayed": STEP}`` at the first; runs for SECONDS.
"""

from __future__ import annotations

import sys
import time

import rclpy
from std_msgs.msg import String

from mats_ros.ros import qos, topics
from mats_ros.ros.codecs import encode_goal
from mats_ros.ros.spin import make_executor, spin_until


def main() -> int:
    mode = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node("probe", start_parameter_services=False, enable_rosout=False)
    executor = make_executor()
    executor.add_node(node)
    try:
        if mode == "goals":
            robot, hz, seconds = int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
            pub = node.create_publisher(String, topics.robot_topic(robot, "goal"), qos.LATCHED)
            announced = [False]

            def tick():
                pub.publish(String(data=encode_goal(robot, 0, (1, 1), 0)))
                if not announced[0] and pub.get_subscription_count() > 0:
                    announced[0] = True
                    print('{"matched": true}', flush=True)

            node.create_timer(1.0 / hz, tick)
            spin_until(executor, lambda: False, timeout_s=seconds, tick_s=0.01)
        elif mode == "metrics":
            seconds = float(sys.argv[2])
            node.create_subscription(String, topics.METRICS, lambda m: print(m.data, flush=True), qos.FLEET)
            matched = [False]

            def announce():
                if not matched[0] and node.count_publishers(topics.METRICS) > 0:
                    matched[0] = True
                    print('{"matched": true}', flush=True)

            node.create_timer(0.05, announce)
            spin_until(executor, lambda: False, timeout_s=seconds, tick_s=0.01)
        elif mode == "replay":
            robot, step, seconds = int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
            import json

            topic = topics.robot_topic(robot, "observation")
            pub = node.create_publisher(String, topic, qos.LATCHED)
            state = {"text": None, "next": 0.0, "count": 0}

            def on_obs(msg):
                try:
                    body = json.loads(msg.data)
                except ValueError:
                    return
                if isinstance(body, dict) and body.get("step") == step and state["text"] is None:
                    state["text"], state["next"] = msg.data, time.monotonic() + 0.3

            def tick():
                if state["text"] is not None and time.monotonic() >= state["next"]:
                    state["next"] = time.monotonic() + 0.5
                    pub.publish(String(data=state["text"]))
                    state["count"] += 1
                    if state["count"] == 1:
                        print(json.dumps({"replayed": step}), flush=True)

            node.create_subscription(String, topic, on_obs, qos.LATCHED_READER)
            node.create_timer(0.02, tick)
            spin_until(executor, lambda: False, timeout_s=seconds, tick_s=0.01)
        else:
            raise SystemExit(f"unknown mode {mode!r}")
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
