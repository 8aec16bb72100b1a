"""Perception: object poses from camera images (SIFT, homographies, lifting to 6D).

It knows no robot and no tree (``make lint``'s import contracts hold it); docs/perception.md.
"""
