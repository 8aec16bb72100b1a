"""Planning with a learned dynamics model: the planning scene, batched rollout, costs, optimisers, the planner and its worker pool."""
