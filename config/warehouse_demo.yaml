# The warehouse demo: 32 robots on the paper's 33x46 RHCR warehouse.
# ros2 launch mats_ros fleet.launch.py params_file:=$(ros2 pkg prefix mats_ros)/share/mats_ros/config/warehouse_demo.yaml
# mats-ros fleet --scenario config/warehouse_demo.yaml
# `/**` applies to every node: the world reads map..deadline_s, each planner reads planner,
# planner_config and seed (its `robot` id comes from the launch file / --robots).
/**:
  ros__parameters:
    map: warehouse
    robots: 32
    seed: 0
    steps: 512
    obs_radius: 5
    deadline_s: 1.0          # seconds per step; 0 = wait for every robot (reproducible runs)
    planner: greedy          # or cost-tracer, mats-lp (the paper's planner; slower per decision), mats-lp-lanes (dense warehouses)
    planner_config: "{}"     # planner options as a JSON object, e.g. '{"expansions": 250}'
