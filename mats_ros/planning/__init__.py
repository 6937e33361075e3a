"""Planners: observation -> action, one object per robot. MATS-LP and the baselines."""
