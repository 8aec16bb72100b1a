"""Where the gripper's particles sit in the grip-site frame, per key pose, from the data.

The gripper's particles are points on its finger boxes, so their layout in the grip-site
frame changes with the finger opening (open, closed on nothing, closed on the item). A
planner knows the key poses it will command but not the finger openings the robot will
reach, so it uses, for key pose k of a skill, the median layout recorded when that key
pose was reached in the training data (the label ``start`` for the scene before the skill).
The layouts are computed in :func:`models.dynamics.training.train` and stored in the checkpoint.
"""

from __future__ import annotations

import numpy as np

from models.dynamics.dataset import Episode
from skills.geometry.rotations import quaternion_to_matrix


def local_layout(gripper_particles_m: np.ndarray, gripper_pose: np.ndarray) -> np.ndarray:
    """Gripper particles (G, 3) in the frame of the grip-site pose (7: position, wxyz)."""
    rotation = quaternion_to_matrix(gripper_pose[3:7])
    return (gripper_particles_m - gripper_pose[:3]) @ rotation


def layouts_from_episodes(episodes: list[Episode]) -> dict[str, np.ndarray]:
    """Median layout (G, 3) per key-pose label over every recorded frame of ``episodes``."""
    by_label: dict[str, list[np.ndarray]] = {}
    for episode in episodes:
        for frame, label in enumerate(episode.labels):
            by_label.setdefault(label, []).append(
                local_layout(episode.gripper_particles[frame], episode.gripper_poses[frame])
            )
    return {
        label: np.median(np.stack(layouts), axis=0).astype(np.float32) for label, layouts in by_label.items()
    }
