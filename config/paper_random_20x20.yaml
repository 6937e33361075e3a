# The paper's random family: 20x20 maps, obstacle density 0-30 %, 32 or 64 agents, L = 512.
# One instance of it (density 20 %, map seed 0); change `map: random-20-<density%>-<map seed>`,
# `robots` and `seed` for the others. Deadline 0: every robot decides every step, as in the paper.
/**:
  ros__parameters:
    map: random-20-20-0
    robots: 32
    seed: 0
    steps: 512
    obs_radius: 5
    deadline_s: 0.0
    planner: mats-lp
    planner_config: "{}"
