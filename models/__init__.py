"""Learned object-interaction dynamics: particles, graphs, the GNN and its baselines."""
