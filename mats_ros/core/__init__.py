"""World rules, maps, instances and the observation model. numpy (and scipy) only."""
