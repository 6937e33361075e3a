# The paper's warehouse family: 33x46 RHCR warehouse, up to 192 agents (here 64), L = 512.
/**:
  ros__parameters:
    map: warehouse
    robots: 64
    seed: 0
    steps: 512
    obs_radius: 5
    deadline_s: 0.0
    planner: mats-lp
    planner_config: "{}"
