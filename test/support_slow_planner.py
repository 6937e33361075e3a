"""A planner process (the real ``mats_ros.ros.planner_node.main``) whose MATS-LP evaluator is
slowed down on purpose, for the deadline test. Not a test module.

``python support_slow_planner.py LOG.json --robots 0-7 --ros-args ...``: registers
``slow-mats-lp`` (MATS-LP whose every network call sleeps ``SLOW_EVAL_S``), runs the planner
process, and at exit writes to LOG.json the intervals during which the evaluator was busy and
the times at which goal callbacks ran (``time.monotonic``, seconds).
"""

from __future__ import annotations

import atexit
import json
import sys
import time

from mats_ros.planning import registry
from mats_ros.planning.mats_lp import MatsLpPlanner, config_from_options, default_evaluator
from mats_ros.ros import planner_node

SLOW_EVAL_S = 0.004
busy: list[list[float]] = []
goal_callbacks: list[float] = []


class SlowEvaluator:
    """The shipped CostTracer evaluator, ``SLOW_EVAL_S`` slower per call (releases the GIL like a
    network runtime does)."""

    def __init__(self):
        self.inner = default_evaluator()
        self.normalisation = self.inner.normalisation

    def __call__(self, features):
        t0 = time.monotonic()
        time.sleep(SLOW_EVAL_S)
        out = self.inner(features)
        busy.append([t0, time.monotonic()])
        return out


_EVALUATOR = None


def make_slow(grid, robot, config, rng, cost_to_go=None):
    global _EVALUATOR
    _EVALUATOR = _EVALUATOR or SlowEvaluator()
    # no evaluation cache: every expansion calls the slow network, so a 250-expansion search of
    # 8 robots in lockstep needs >= 250 * SLOW_EVAL_S = 1 s whatever the machine (with the fleet
    # cache, repeated situations made 250 expansions fit a 0.3 s deadline on a fast CPU)
    options = {"cache": "off", **dict(config)}
    return MatsLpPlanner(grid, robot, config_from_options(options), rng, cost_to_go, evaluator=_EVALUATOR)


def main() -> int:
    log_path, argv = sys.argv[1], [sys.argv[0]] + sys.argv[2:]
    registry.planner_names()  # load the built-in planners first
    registry.register("slow-mats-lp", "MATS-LP with a slowed-down evaluator (tests)")(make_slow)
    original = planner_node.PlannerNode._on_goal

    def on_goal(self, msg):
        goal_callbacks.append(time.monotonic())
        original(self, msg)

    planner_node.PlannerNode._on_goal = on_goal
    atexit.register(lambda: open(log_path, "w").write(json.dumps({"busy": busy, "goal_callbacks": goal_callbacks})))
    return planner_node.main(argv)


if __name__ == "__main__":
    sys.exit(main())
