"""A cell opened on its backend: the composition root, the session, its services, the planner, the run and the report."""
