"""Training of the ST-Transformer: the planner-facing half (expert labels, rollouts, the
pipeline, held-out evaluation). The model, its features, the compiled forward, weights files
and the torch fit loop live in :mod:`..core.learning`, which imports nothing from the planners.
"""
