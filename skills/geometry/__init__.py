"""Geometry every layer shares: rotations in NumPy (:mod:`.rotations`) and batched in torch (:mod:`.batched_rotations`)."""
