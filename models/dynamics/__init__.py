"""Learned dynamics: particles, the dataset format, graphs, the GNNs and baselines, training and metrics."""
