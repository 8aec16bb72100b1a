"""Perception: object poses from camera images (SIFT, homographies). The perception issue
fills this package; it will know no robot and no tree."""
