"""CostTracer: features, the network, fast batched inference and PPO training.

Importing this package (and ``features``/``evaluator``) never imports torch; ``network``,
``ppo`` and ``train`` do.
"""
