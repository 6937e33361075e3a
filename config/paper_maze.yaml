# The paper's maze family (PRIMAL2-style mazes 10x10, 20x20, 30x30). Here: a 21x21 perfect maze
# with 1-cell corridors (`maze-<size>-<corridor width>-<seed>`), 32 agents, L = 512.
/**:
  ros__parameters:
    map: maze-21-1-0
    robots: 32
    seed: 0
    steps: 512
    obs_radius: 5
    deadline_s: 0.0
    planner: mats-lp
    planner_config: "{}"
